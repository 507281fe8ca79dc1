"""Cost of a learner update on a real training state, denormal flushing on vs off.

A fresh net (bench/learner_update.py) has no denormal numbers; a trained one does: Adam's first
moment of a weight whose gradient stays 0 decays by beta1 per step into the denormal range,
where x86 arithmetic is ~100x slower. This bench loads a CarRacing checkpoint saved with its
replay (``python -m dqnlib campaign SPEC --save-replay`` keeps ``checkpoint.pt`` +
``replay-<step>-*.pt`` in the run directory; copy both, and config.json, elsewhere while the run
goes on), rebuilds the agent and the replay, and times ``agent.update`` on batches from that
replay and, separately, ``optimizer.step()``: flushing on and off alternated round by round in
one process, each round starting from the same state. That state: a fresh agent (the run's
config) trained ``--prepare-updates`` updates on batches of the checkpoint's replay with
flushing off, as the stock kernels train (a checkpoint written with flushing on holds no
denormals: they were flushed to 0). The checkpoint's own denormal share is recorded too.
Prints JSON.

    python bench/denormal_update.py CKPT_DIR --rounds 3 \
        --out bench/results/denormal_update.json
"""

from __future__ import annotations

import argparse
import copy
import json
import statistics
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.env_speed import cpu_model  # noqa: E402
from dqnlib import kernels  # noqa: E402
from dqnlib.agent import DQNAgent  # noqa: E402
from dqnlib.config import DQNConfig  # noqa: E402
from dqnlib.replay import FrameReplayBuffer  # noqa: E402
from dqnlib.runs import from_torch_tree, safe_load  # noqa: E402

TINY = torch.finfo(torch.float32).tiny


def denormal_share(optimizer: torch.optim.Optimizer) -> dict[str, float]:
    """Share of denormal entries in Adam's moments (all parameters pooled)."""
    out = {}
    for key in ("exp_avg", "exp_avg_sq"):
        n = den = 0
        for st in optimizer.state.values():
            a = st[key].abs()
            n += a.numel()
            den += int(((a > 0) & (a < TINY)).sum())
        out[key] = den / max(n, 1)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("ckpt_dir", type=Path, help="holds checkpoint.pt, its replay and config.json")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--updates", type=int, default=60, help="timed updates per round and variant")
    ap.add_argument(
        "--prepare-updates",
        type=int,
        default=3000,
        help="updates with flushing off before timing (see above)",
    )
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    meta = json.loads((a.ckpt_dir / "config.json").read_text())
    cfg = DQNConfig.from_dict(meta["dqn"])
    ck = safe_load(a.ckpt_dir / "checkpoint.pt")
    replay_state = from_torch_tree(safe_load(a.ckpt_dir / ck["replay_file"]))
    obs_shape, n_actions = tuple(meta["obs_shape"]), int(meta["n_actions"])
    replay = FrameReplayBuffer(
        cfg.buffer_size, obs_shape[1:], obs_shape[0], seed=1, channels_first=len(obs_shape) == 4
    )  # as dqnlib.train stores RGB
    replay.load_state_dict(replay_state)
    kernels.set_fast_kernels(True)
    kernels.set_flush_denormal(False)
    ck_agent = DQNAgent(obs_shape, n_actions, cfg, device="cpu")
    ck_agent.load_state_dict(ck["agent"])
    loaded_share = denormal_share(ck_agent.optimizer)
    del ck_agent
    # A fresh agent trained with flushing off, as the stock kernels train: the denormals appear
    # and stay (0.9 x the smallest denormals rounds back to themselves, so a moment whose
    # gradient has become 0 for good never reaches 0).
    agent = DQNAgent(obs_shape, n_actions, cfg, device="cpu")
    kernels.set_flush_denormal(False)
    growth = []
    t = time.perf_counter()
    for i in range(1, a.prepare_updates + 1):
        agent.update(replay.sample(cfg.batch_size))
        if i % 500 == 0:
            growth.append(
                {
                    "updates": i,
                    "seconds": round(time.perf_counter() - t, 1),
                    "exp_avg_denormal": round(denormal_share(agent.optimizer)["exp_avg"], 4),
                }
            )
            print(json.dumps(growth[-1]), file=sys.stderr)
    prepare_s = time.perf_counter() - t
    start = copy.deepcopy(agent.state_dict())
    records = []
    for r in range(a.rounds):
        for flush in (False, True):
            kernels.set_flush_denormal(False)  # load the state with its denormals intact
            agent.load_state_dict(copy.deepcopy(start))
            share = denormal_share(agent.optimizer)
            kernels.set_flush_denormal(flush)
            batches = [replay.sample(cfg.batch_size) for _ in range(a.updates + 5)]
            for b in batches[:5]:  # warm-up
                agent.update(b)
            t = time.perf_counter()
            for b in batches[5:]:
                agent.update(b)
            update_ms = 1000 * (time.perf_counter() - t) / a.updates
            for p in agent.online.parameters():  # Adam alone: the last gradients again
                p.grad = torch.zeros_like(p) if p.grad is None else p.grad
            t = time.perf_counter()
            for _ in range(a.updates):
                agent.optimizer.step()
            adam_ms = 1000 * (time.perf_counter() - t) / a.updates
            rec = {
                "round": r,
                "flush_denormal": flush,
                "update_ms": round(update_ms, 2),
                "adam_step_ms": round(adam_ms, 2),
                "denormal_share_at_start": {k: round(v, 4) for k, v in share.items()},
            }
            records.append(rec)
            print(json.dumps(rec), file=sys.stderr)
    summary = {}
    for flush in (False, True):
        rows = [x for x in records if x["flush_denormal"] is flush]
        summary[f"flush={flush}"] = {
            "update_ms_median": statistics.median(x["update_ms"] for x in rows),
            "adam_step_ms_median": statistics.median(x["adam_step_ms"] for x in rows),
        }
    off, on = summary["flush=False"], summary["flush=True"]
    summary["update_ratio_off_over_on"] = round(off["update_ms_median"] / on["update_ms_median"], 2)
    out = {
        "bench": "denormal_update",
        # the checkpoint dir by its name only: no machine paths in committed results
        "args": {k: (v.name if k == "ckpt_dir" else str(v)) for k, v in vars(a).items()},
        "checkpoint_step": ck["step"],
        "denormal_share_in_checkpoint": {k: round(v, 4) for k, v in loaded_share.items()},
        "prepare_seconds": round(prepare_s, 1),
        "prepare_growth": growth,
        "run": {k: meta["dqn"].get(k) for k in ("double", "dueling", "conv", "hidden", "lr")},
        "cpu": cpu_model(),
        "torch": torch.__version__,
        "records": records,
        "summary": summary,
    }
    text = json.dumps(out, indent=1)
    if a.out:
        a.out.write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
