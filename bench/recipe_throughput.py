"""End-to-end training throughput of dqnlib's own recipes, with the split of the time.

Runs ``dqnlib.train.train`` on ``make_carracing`` (render skip on, the default) for each named
variant, alternating the variants round by round (A B C A B C ...) so that background load hits
all alike, each in a fresh subprocess. Reports env frames/s, agent steps/s and where the wall
time went: ``act`` (the greedy forward passes), ``update`` (the gradient steps), ``env wait``
(time blocked on the env: all of the env with overlap off, only what the update did not hide
with overlap on) and ``other`` (replay, wrappers, logging, Python).

    python bench/recipe_throughput.py --steps 20000 --rounds 1 \
        --variants small_overlap,small_inproc,nature_overlap --out bench/results/recipe.json
    python bench/recipe_throughput.py --steps 6000 --rounds 2 \
        --variants small_inproc,small_inproc_stock --out bench/results/recipe_kernels.json
    python bench/recipe_throughput.py --steps 20000 --rounds 1 \
        --variants small_inproc,small_inproc_noflush --out bench/results/recipe_flush.json
    python bench/recipe_throughput.py --steps 4000 --rounds 3 \
        --variants small_inproc,small_inproc_nokeep --out bench/results/recipe_mallopt.json
    python bench/recipe_throughput.py --steps 4000 --rounds 2 --pair \
        --variants small_inproc,rgb_inproc --out bench/results/recipe_pair.json
    python bench/recipe_throughput.py --steps 4000 --rounds 3 \
        --variants small_inproc,small_inproc_per --out bench/results/recipe_per.json

``--pair`` runs each variant alone and then two copies of it at once (each its own process,
as ``campaign --jobs 2`` runs two trainings), round by round: whether a second training beside
the first pays on this machine (``pair_gain``: the pair's summed frames/s over the lone run's;
2 would be two independent cores, 1 no gain). The ``rgb_`` variants train on random-colour RGB
frames (``grayscale=False, randomize=True``, as experiments/part1_900_rgb.toml), the others on
gray frames of the standard colours.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.env_speed import cpu_model  # noqa: E402
from bench.timing import time_calls  # noqa: E402

SMALL = [[16, 8, 4], [32, 4, 2]]
NATURE = [[32, 8, 4], [64, 4, 2], [64, 3, 1]]
BASE = {  # the campaign's learner settings (method flags per variant)
    "buffer_size": 100_000,
    "learning_starts": 1_000,
    "batch_size": 32,
    "train_every": 4,
    "target_update": 2_500,
    "lr": 2.5e-4,
    "eps_decay_steps": 50_000,
    "double": True,
    "dueling": True,
}
VARIANTS = {  # name: (config overrides, overlap, torch threads)
    "small_overlap": ({"conv": SMALL, "hidden": [256]}, True, 1),
    "small_overlap_t2": ({"conv": SMALL, "hidden": [256]}, True, 2),
    "small_inproc": ({"conv": SMALL, "hidden": [256]}, False, 1),
    "small_bf16_overlap": ({"conv": SMALL, "hidden": [256], "bf16": True}, True, 1),
    "nature_overlap": ({"conv": NATURE, "hidden": [512]}, True, 1),
    "nature_inproc": ({"conv": NATURE, "hidden": [512]}, False, 1),
    "nature_bf16_overlap": ({"conv": NATURE, "hidden": [512], "bf16": True}, True, 1),
    "small_inproc_stock": ({"conv": SMALL, "hidden": [256]}, False, 1),
    "nature_inproc_stock": ({"conv": NATURE, "hidden": [512]}, False, 1),
    "small_inproc_noflush": ({"conv": SMALL, "hidden": [256]}, False, 1),
    "small_inproc_nokeep": ({"conv": SMALL, "hidden": [256]}, False, 1),
    "rgb_inproc": ({"conv": SMALL, "hidden": [256]}, False, 1),
    "small_inproc_per": (  # prioritized replay, the lever run's settings (part1_900_levers)
        {"conv": SMALL, "hidden": [256], "per_alpha": 0.6, "per_beta": 0.4,
         "per_beta_steps": 750_000}, False, 1),
}  # fmt: skip
STOCK = {"small_inproc_stock", "nature_inproc_stock"}
"""Variants on torch's stock kernels (--stock-kernels); the others use dqnlib.kernels (the
default since it was added; results files from before it measured stock kernels)."""
NO_FLUSH = {"small_inproc_noflush"}
"""Variants on dqnlib.kernels without denormal flushing (results files from before session 5
measured without it: it did not exist)."""
NO_KEEP = {"small_inproc_nokeep"}
"""Variants with glibc's default freeing (dqnlib.kernels.keep_freed_memory off; results files
from before the kernels existed measured that). Every variant records its minor page
faults per agent step and its user and system CPU seconds."""
ENV = {"continuous": True, "action_set": "basic5", "early_stop_patience": 25}
RGB = {"grayscale": False, "randomize": True}
"""The env settings of the ``rgb_`` variants, on top of ENV."""


def child(variant: str, steps: int) -> dict:
    import resource

    import torch

    from dqnlib import kernels
    from dqnlib.agent import DQNAgent
    from dqnlib.carracing import make_carracing
    from dqnlib.config import DQNConfig
    from dqnlib.kernels import set_fast_kernels
    from dqnlib.train import train
    from dqnlib.worker import EnvWorker, InProcessEnv

    overrides, overlap, threads = VARIANTS[variant]
    torch.set_num_threads(threads)
    set_fast_kernels(variant not in STOCK)
    kernels.FLUSH_ON_CPU = variant not in NO_FLUSH
    kernels.KEEP_ON_CPU = variant not in NO_KEEP
    cfg = DQNConfig(**{**BASE, **overrides})
    spent = {"act": 0.0, "update": 0.0, "env wait": 0.0}

    time_calls(spent, DQNAgent, "act", "act")
    time_calls(spent, DQNAgent, "update", "update")
    time_calls(spent, EnvWorker, "step_wait", "env wait")
    time_calls(spent, InProcessEnv, "step_wait", "env wait")
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    t0 = time.perf_counter()
    env = ENV | (RGB if variant.startswith("rgb_") else {})
    res = train(make_carracing(**env), cfg, steps, None, progress=False, overlap=overlap,
                log=lambda m: None)  # fmt: skip
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    split = {k: round(v / wall, 3) for k, v in spent.items()}
    split["other"] = round(1 - sum(split.values()), 3)
    return {
        "variant": variant,
        "env": env,
        "overlap": overlap,
        "config": overrides,
        "threads": threads,
        "fast_kernels": variant not in STOCK,
        "flush_denormal": kernels.FLUSH_DENORMAL,
        "steps": res.steps,
        "frames": res.frames,
        "seconds": round(wall, 2),
        "frames_per_s": round(res.frames / wall, 1),
        "steps_per_s": round(res.steps / wall, 1),
        "share_of_wall_time": split,
        "keep_freed_memory": kernels.KEEP_FREED,
        "minor_faults_per_step": round((r1.ru_minflt - r0.ru_minflt) / res.steps, 1),
        "user_s": round(r1.ru_utime - r0.ru_utime, 2),
        "system_s": round(r1.ru_stime - r0.ru_stime, 2),
    }


def run_children(variant: str, steps: int, at_once: int) -> list[dict]:
    """``at_once`` measurements of ``variant``, each in its own process, started together."""
    cmd = [sys.executable, __file__, "--child", variant, "--steps", str(steps)]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True) for _ in range(at_once)]
    outs = [p.communicate()[0] for p in procs]
    for p in procs:
        if p.returncode:
            raise RuntimeError(f"{variant}: a child exited with {p.returncode}")
    return [json.loads(o.strip().splitlines()[-1]) for o in outs]


def pair_gain(records: list[dict], variant: str) -> float | None:
    """Per round, the two concurrent copies' summed frames/s over the lone run's; the median.

    >>> recs = [{"variant": "v", "round": 0, "at_once": 1, "frames_per_s": 100.0},
    ...         {"variant": "v", "round": 0, "at_once": 2, "frames_per_s": 80.0},
    ...         {"variant": "v", "round": 0, "at_once": 2, "frames_per_s": 90.0}]
    >>> pair_gain(recs, "v")
    1.7
    """
    gains = []
    for r in sorted({x["round"] for x in records if x["variant"] == variant}):
        sel = [x for x in records if x["variant"] == variant and x["round"] == r]
        one = [x["frames_per_s"] for x in sel if x.get("at_once") == 1]
        two = [x["frames_per_s"] for x in sel if x.get("at_once") == 2]
        if one and len(two) == 2:
            gains.append(sum(two) / one[0])
    return round(statistics.median(gains), 3) if gains else None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=20_000, help="agent steps per measurement")
    p.add_argument("--rounds", type=int, default=1)
    p.add_argument("--variants", default="small_overlap,small_inproc,nature_overlap")
    p.add_argument("--pair", action="store_true", help="each variant alone, then two at once")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.child:
        print(json.dumps(child(a.child, a.steps)), flush=True)
        return 0
    names = a.variants.split(",")
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        p.error(f"unknown variants {unknown}; valid: {list(VARIANTS)}")
    records = [{"cpu": cpu_model(), "args": vars(a) | {"out": str(a.out)}}]
    print(json.dumps(records[0]), flush=True)
    for r in range(a.rounds):
        for n in names:
            for at_once in (1, 2) if a.pair else (1,):
                for i, rec in enumerate(run_children(n, a.steps, at_once)):
                    rec |= {"round": r} | ({"at_once": at_once, "copy": i} if a.pair else {})
                    records.append(rec)
                    print(json.dumps(rec), flush=True)
    runs = records[1:]
    alone = [x for x in runs if x.get("at_once", 1) == 1]
    fps = {n: statistics.median([x["frames_per_s"] for x in alone if x["variant"] == n])
           for n in names}  # fmt: skip
    summary = {"summary": "median env frames/s", "cpu": records[0]["cpu"], "frames_per_s": fps}
    if a.pair:
        summary["pair_gain"] = {n: pair_gain(runs, n) for n in names}
    records.append(summary)
    print(json.dumps(summary), flush=True)
    if a.out:
        a.out.write_text(json.dumps(records, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
