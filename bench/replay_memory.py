"""Replay-buffer memory: dqnlib's FrameReplayBuffer vs SB3's ReplayBuffer at equal capacity.

For (4, 84, 84) uint8 stacked frames (CarRacing after grayscale, resize 84, frame stack 4) and
each capacity, it constructs

* ``dqnlib.replay.FrameReplayBuffer(capacity, (84, 84), 4)`` and reads its ``nbytes``;
* SB3's ``ReplayBuffer`` with ``optimize_memory_usage=False`` (``handle_timeout_termination``
  True, SB3's default) and with ``optimize_memory_usage=True`` (SB3 then requires
  ``handle_timeout_termination=False``), summing the arrays' own ``nbytes``:
  observations + next_observations (when allocated) + actions + rewards + dones + timeouts.

SB3 allocates with ``np.zeros`` and dqnlib likewise, so constructing a 500k buffer touches
almost no pages: ``nbytes`` is the full allocation the buffer will hold once filled. Nothing
is ever filled and RSS is not used. Prints one JSON object per (capacity, buffer), then one
summary per capacity with the ratio dqnlib / SB3-optimized.

    python bench/replay_memory.py --capacities 100000 500000 --out bench/results/replay_memory.json
"""

from __future__ import annotations

import argparse
import gc
import json
import sys
from pathlib import Path

import numpy as np

try:
    from dqnlib.replay import FrameReplayBuffer
except ImportError:  # run from a checkout without the package installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from dqnlib.replay import FrameReplayBuffer

GIB = 2**30


def dqnlib_bytes(capacity: int, stack: int, side: int) -> dict:
    buf = FrameReplayBuffer(capacity, (side, side), stack)
    arrays = {k: int(v.nbytes) for k, v in buf._arrays().items()}
    out = {
        "buffer": "dqnlib.FrameReplayBuffer",
        "capacity": capacity,
        "nbytes": int(buf.nbytes),
        "arrays": arrays,
        "n_frames": int(buf.n_frames),
    }
    del buf
    gc.collect()
    return out


def sb3_bytes(capacity: int, stack: int, side: int, optimize: bool) -> dict:
    from gymnasium import spaces
    from stable_baselines3.common.buffers import ReplayBuffer

    obs_space = spaces.Box(0, 255, (stack, side, side), np.uint8)
    buf = ReplayBuffer(
        capacity,
        obs_space,
        spaces.Discrete(5),
        device="cpu",
        n_envs=1,
        optimize_memory_usage=optimize,
        handle_timeout_termination=not optimize,
    )
    arrays = {
        "observations": buf.observations.nbytes,
        "next_observations": (
            buf.next_observations.nbytes
            if getattr(buf, "next_observations", None) is not None
            else 0
        ),
        "actions": buf.actions.nbytes,
        "rewards": buf.rewards.nbytes,
        "dones": buf.dones.nbytes,
        "timeouts": buf.timeouts.nbytes,
    }
    out = {
        "buffer": f"sb3.ReplayBuffer(optimize_memory_usage={optimize})",
        "capacity": capacity,
        "nbytes": int(sum(arrays.values())),
        "arrays": {k: int(v) for k, v in arrays.items()},
    }
    del buf
    gc.collect()
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--capacities", type=int, nargs="+", default=[100_000, 500_000], help="transitions"
    )
    parser.add_argument("--stack", type=int, default=4, help="stacked frames per observation")
    parser.add_argument("--side", type=int, default=84, help="frame side in pixels")
    parser.add_argument("--out", type=Path, default=None, help="also write all records here")
    args = parser.parse_args(argv)

    import stable_baselines3
    import torch

    records: list[dict] = []

    def emit(rec: dict) -> None:
        records.append(rec)
        print(json.dumps(rec), flush=True)

    for cap in args.capacities:
        rows = [
            dqnlib_bytes(cap, args.stack, args.side),
            sb3_bytes(cap, args.stack, args.side, optimize=False),
            sb3_bytes(cap, args.stack, args.side, optimize=True),
        ]
        for r in rows:
            r["bytes_per_transition"] = round(r["nbytes"] / cap, 2)
            r["gib"] = round(r["nbytes"] / GIB, 3)
            emit(r)
        ours, sb3_plain, sb3_opt = (r["nbytes"] for r in rows)
        ratio_opt = ours / sb3_opt
        emit(
            {
                "summary": "replay bytes, dqnlib / SB3",
                "capacity": cap,
                "obs_shape": [args.stack, args.side, args.side],
                "dqnlib_gib": rows[0]["gib"],
                "sb3_gib": rows[1]["gib"],
                "sb3_optimized_gib": rows[2]["gib"],
                "ratio_vs_sb3": round(ours / sb3_plain, 4),
                "ratio_vs_sb3_optimized": round(ratio_opt, 4),
                "goal_at_most_quarter_of_optimized": ratio_opt <= 0.25,
            }
        )
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        meta = {
            "bench": "replay_memory",
            "argv": sys.argv[1:] if argv is None else argv,
            "versions": {
                "numpy": np.__version__,
                "torch": torch.__version__,
                "stable_baselines3": stable_baselines3.__version__,
            },
        }
        args.out.write_text(json.dumps({**meta, "records": records}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
