"""The RGB learner update fed (B, S, H, W, 3) batches against (B, S, 3, H, W) ones.

``ConvQNet`` folds an RGB stack to ``3S`` channels. From the env's layout, ``(B, S, H, W, 3)``,
that is a transposing copy in each of the update's three forward passes; from the replay's
channel-first layout (``FrameReplayBuffer(channels_first=True)``, what ``dqnlib.train`` uses
for RGB stacks), a view. Two agents with the same weights and optimizer state update on the
same transitions in the two layouts, alternated round by round (1 torch thread, batch 32, the
900 recipe's net: small CNN, 256 head, Double DQN). The losses must come out equal bit for bit
(the same values reach conv1 in the same order); the script stops if they do not.

    python bench/rgb_layout.py --rounds 10 --out bench/results/rgb_layout.json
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
from dqnlib.config import SMALL_CONV, DQNConfig  # noqa: E402
from dqnlib.replay import Batch  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=10)
    p.add_argument("--updates", type=int, default=5, help="updates per variant and round")
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    b, shape = 32, (4, 84, 84, 3)
    cfg = DQNConfig(conv=SMALL_CONV, hidden=(256,), double=True, dueling=False)
    agents = {"hwc": DQNAgent(shape, 8, cfg, device="cpu"),
              "chw": DQNAgent(shape, 8, cfg, device="cpu")}  # fmt: skip
    agents["chw"].online.load_state_dict(agents["hwc"].online.state_dict())
    agents["chw"].target.load_state_dict(agents["hwc"].target.state_dict())
    g = torch.Generator().manual_seed(0)
    obs = torch.randint(0, 256, (b, *shape), dtype=torch.uint8, generator=g)
    nxt = torch.randint(0, 256, (b, *shape), dtype=torch.uint8, generator=g)
    act, rew = torch.randint(0, 8, (b,), generator=g), torch.randn(b, generator=g)

    def chw(x):
        return x.permute(0, 1, 4, 2, 3).contiguous()

    batches = {"hwc": Batch(obs, act, rew, nxt, torch.zeros(b)),
               "chw": Batch(chw(obs), act, rew, chw(nxt), torch.zeros(b))}  # fmt: skip
    losses = {k: [agents[k].update(batches[k]) for _ in range(3)] for k in agents}
    if losses["hwc"] != losses["chw"]:
        raise SystemExit(f"the layouts' losses differ: {losses}")
    recs = [{"cpu": cpu_model(), "torch": torch.__version__, "threads": 1, "batch": b,
             "obs_shape": shape, "losses_equal": True}]  # fmt: skip
    for r in range(a.rounds):
        for k, agent in agents.items():
            t = time.perf_counter()
            for _ in range(a.updates):
                agent.update(batches[k])
            ms = (time.perf_counter() - t) / a.updates * 1e3
            recs.append({"layout": k, "round": r, "update_ms": round(ms, 2)})
            print(json.dumps(recs[-1]), flush=True)
    med = {k: statistics.median(x["update_ms"] for x in recs[1:] if x["layout"] == k)
           for k in agents}  # fmt: skip
    recs.append({"summary": "median update ms", **med, "ratio_chw_to_hwc": round(
        med["chw"] / med["hwc"], 3)})  # fmt: skip
    print(json.dumps(recs[-1]))
    if a.out:
        a.out.write_text(json.dumps(recs, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
