"""Cost of one learner update and one greedy action, per Q-net and numeric setting.

One process, alternating the variants round by round (A B C ... A B C ...), batch 32 of
(4, 84, 84) uint8 frame stacks, Double Dueling DQN update (grad pass on obs, separate no-grad
passes of online and target on next_obs), Adam, 1 torch thread unless --threads; torch's stock
kernels or dqnlib.kernels' (fast_kernels: the first conv's weight gradient as a dilated conv,
fused Adam). Prints JSON.

    python bench/learner_update.py --rounds 3 --out bench/results/learner_update.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.env_speed import cpu_model  # noqa: E402
from dqnlib.agent import DQNAgent  # noqa: E402
from dqnlib.config import NATURE_CONV, SMALL_CONV, DQNConfig  # noqa: E402
from dqnlib.kernels import set_fast_kernels  # noqa: E402
from dqnlib.replay import Batch  # noqa: E402

NETS = {"small": (SMALL_CONV, (256,)), "nature": (NATURE_CONV, (512,))}


def _channels_last(agent: DQNAgent) -> None:
    """NHWC weights and input (oneDNN's preferred CPU layout) instead of the default NCHW."""
    for net in (agent.online, agent.target):
        net.trunk.to(memory_format=torch.channels_last)

        def forward(obs, n=net):
            x = obs.float().div(255.0).contiguous(memory_format=torch.channels_last)
            return n.head(n.trunk(x))

        net.forward = forward


def measure(net: str, bf16: bool, layout: str, updates: int, acts: int, fast: bool = False) -> dict:
    conv, hidden = NETS[net]
    cfg = DQNConfig(conv=conv, hidden=hidden, double=True, dueling=True, bf16=bf16)
    set_fast_kernels(fast)
    agent = DQNAgent((4, 84, 84), 5, cfg, device="cpu")
    if layout == "channels_last":
        _channels_last(agent)
    b = 32
    obs = torch.randint(0, 255, (b, 4, 84, 84), dtype=torch.uint8)
    batch = Batch(obs, torch.randint(0, 5, (b,)), torch.randn(b), obs.clone(), torch.zeros(b))
    for _ in range(3):
        agent.update(batch)
    t = time.perf_counter()
    for _ in range(updates):
        agent.update(batch)
    upd = (time.perf_counter() - t) / updates
    one = obs[0].numpy()
    t = time.perf_counter()
    for _ in range(acts):
        agent.act(one, 0.0)
    act = (time.perf_counter() - t) / acts
    return {"net": net, "bf16": bf16, "layout": layout, "fast_kernels": fast,
            "update_ms": round(upd * 1e3, 2), "act_ms": round(act * 1e3, 3)}  # fmt: skip


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--updates", type=int, default=15)
    p.add_argument("--acts", type=int, default=100)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    variants = [
        (n, bf, lay, fu)
        for n in NETS
        for bf in (False, True)
        for lay in ("channels_last", "plain")
        for fu in (False, True)
    ]
    recs = [{"cpu": cpu_model(), "threads": a.threads, "torch": torch.__version__}]
    for r in range(a.rounds):
        for n, bf, lay, fu in variants:
            rec = measure(n, bf, lay, a.updates, a.acts, fu) | {"round": r}
            recs.append(rec)
            print(json.dumps(rec), flush=True)
    med = {}
    for n, bf, lay, fu in variants:
        key = ("net", "bf16", "layout", "fast_kernels")
        sel = [x for x in recs[1:] if tuple(x.get(k, False) for k in key) == (n, bf, lay, fu)]
        med[f"{n} bf16={bf} {lay} fast_kernels={fu}"] = {
            "update_ms": statistics.median(x["update_ms"] for x in sel),
            "act_ms": statistics.median(x["act_ms"] for x in sel),
        }
    recs.append({"summary": "median ms", **med})
    print(json.dumps(recs[-1], indent=1))
    if a.out:
        a.out.write_text(json.dumps(recs, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
