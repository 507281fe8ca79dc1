"""What saving the replay with a checkpoint costs: whole (the replay's arrays copied and written
in one torch file, as before session 23) against chunked (dqnlib.runs.save_replay_state:
content-addressed chunks, a chunk on disk already not written again).

A FrameReplayBuffer of the 900 recipe's size (200,000 transitions of 84x84 frames, stack 4) is
filled with random frames; then per round: the whole save, the chunked save into a fresh dir
(its first checkpoint), and, after 10,000 more steps (a checkpoint's worth at
``checkpoint_every = 10_000``), the chunked save again into that dir. Seconds and bytes
written for each, and the peak of extra memory is not measured here.

    python bench/replay_checkpoint.py --rounds 2 --out bench/results/replay_checkpoint.json
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dqnlib.replay import FrameReplayBuffer  # noqa: E402
from dqnlib.runs import (  # noqa: E402
    REPLAY_CHUNKS,
    atomic_torch_save,
    save_replay_state,
    to_torch_tree,
)


def add_steps(buf: FrameReplayBuffer, n: int, rng: np.random.Generator, episode: int = 250):
    frame = lambda: rng.integers(0, 256, (84, 84), dtype=np.uint8)  # noqa: E731
    obs = np.stack([frame()] * 4)
    for t in range(n):
        if t % episode == 0:
            obs = np.stack([frame()] * 4)
        nxt = np.concatenate([obs[1:], frame()[None]])
        buf.add(obs, 0, 0.0, nxt, terminated=t % episode == episode - 1, truncated=False)
        obs = nxt


def du(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--capacity", type=int, default=200_000)
    p.add_argument("--new-steps", type=int, default=10_000)
    p.add_argument("--dir", type=Path, default=ROOT / "runs_scratch", help="where files go")
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args(argv)
    rng = np.random.default_rng(0)
    buf = FrameReplayBuffer(a.capacity, (84, 84), stack=4, seed=0)
    add_steps(buf, a.capacity, rng)
    rows = []
    a.dir.mkdir(parents=True, exist_ok=True)
    for r in range(a.rounds):
        with tempfile.TemporaryDirectory(dir=a.dir) as tmp:
            t = Path(tmp)
            whole, chunked = t / "whole", t / "chunked"
            whole.mkdir()
            chunked.mkdir()
            t0 = time.perf_counter()
            atomic_torch_save(to_torch_tree(buf.state_dict()), whole / "replay-1.pt")
            rows.append({"round": r, "save": "whole", "seconds": time.perf_counter() - t0,
                         "bytes_written": du(whole)})  # fmt: skip
            t0 = time.perf_counter()
            save_replay_state(buf.state_dict(copy=False), chunked, "replay-1.pt")
            first = du(chunked)
            rows.append({"round": r, "save": "chunked, first", "seconds": time.perf_counter() - t0,
                         "bytes_written": first})  # fmt: skip
            add_steps(buf, a.new_steps, rng)
            t0 = time.perf_counter()
            save_replay_state(buf.state_dict(copy=False), chunked, "replay-2.pt")
            rows.append({"round": r, "save": f"chunked, after {a.new_steps:,} new steps",
                         "seconds": time.perf_counter() - t0,
                         "bytes_written": du(chunked) - first})  # fmt: skip
            shutil.rmtree(chunked / REPLAY_CHUNKS)
        for row in rows[-3:]:
            print(json.dumps(row))
    out = {"capacity": a.capacity, "frame": [84, 84], "stack": 4, "rows": rows}
    if a.out:
        a.out.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
