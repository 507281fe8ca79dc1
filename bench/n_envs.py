"""End-to-end throughput of the 900 recipe at n_envs = 1, 2, 4 (envs stepped side by side).

Trains ``experiments/part1_900.toml``'s recipe (its method, ``[dqn]`` and env settings, read
from the spec so they stay the recipe's) with ``dqnlib.train.train`` for each variant,
alternating the variants round by round (A B C A B C ...) so that background load hits all
alike, each in a fresh subprocess. Every variant makes the same updates per env frame
(``train_every`` agent steps of all envs together apart; each record has its update count and
``updates_per_frame``). Reports env frames/s, agent steps/s and where the wall time went:
``act`` (the greedy forward passes, batched over the envs), ``update`` (the gradient steps),
``env wait`` (time blocked on the envs: what the update did not hide) and ``other`` (replay,
wrappers, logging, Python). The first record holds the CPU (``lscpu``) and the arguments.

    python bench/n_envs.py --steps 8000 --rounds 2 --variants n1,n2,n4 \
        --out bench/results/n_envs.json
    python bench/n_envs.py --steps 8000 --rounds 2 --variants n1,n1_overlap,n2 \
        --out bench/results/n_envs_overlap.json
    python bench/n_envs.py --steps 4000 --rounds 1 --variants n1,n2,n4 --device cuda \
        --out bench/results/n_envs_cuda.json   # the learner on the GPU, the envs on the CPUs
    # smoke test (seconds): python bench/n_envs.py --steps 60 --learning-starts 32

The issue's goal on a 2-core machine: ``n2`` >= 1.6x ``n1`` in env frames/s (the summary's
``speedup_vs_n1``). Measure on an otherwise idle machine: the variants' processes use as many
cores as they have envs (plus the learner).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.env_speed import cpu_model  # noqa: E402
from bench.timing import time_calls  # noqa: E402

SPEC = ROOT / "experiments" / "part1_900.toml"
VARIANTS = {  # name: (n_envs, overlap: None = train's default, workers for n_envs > 1)
    "n1": (1, False),  # one env in-process: how the recipe trains today
    "n1_overlap": (1, True),  # one env in a worker process
    "n2": (2, None),
    "n4": (4, None),
}


def lscpu() -> dict[str, str]:
    """``lscpu``'s fields that say what the cores are (empty where lscpu is missing)."""
    keep = ("Model name", "CPU(s)", "Thread(s) per core", "Core(s) per socket", "Socket(s)",
            "CPU max MHz", "L2 cache", "L3 cache", "Hypervisor vendor")  # fmt: skip
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return {}
    fields = dict(line.split(":", 1) for line in out.splitlines() if ":" in line)
    return {k: fields[k].strip() for k in keep if k in fields}


def recipe(learning_starts: int | None):
    """The 900 recipe's DQNConfig and env settings (its first run's; seed 0)."""
    from dqnlib.campaign import parse_spec
    from dqnlib.config import preset

    run = parse_spec(SPEC).runs[0]
    dqn = dict(run.dqn)
    if learning_starts is not None:
        dqn["learning_starts"] = learning_starts
    return preset(run.method, **dqn), run.env


def child(variant: str, steps: int, learning_starts: int | None, device: str | None) -> dict:
    import resource

    import torch

    from dqnlib.agent import DQNAgent
    from dqnlib.envs import make_env
    from dqnlib.train import train
    from dqnlib.worker import EnvWorker, InProcessEnv

    n_envs, overlap = VARIANTS[variant]
    torch.set_num_threads(1)
    cfg, env_config = recipe(learning_starts)
    spent = {"act": 0.0, "update": 0.0, "env wait": 0.0}

    time_calls(spent, DQNAgent, "act", "act")
    time_calls(spent, DQNAgent, "act_batch", "act")
    time_calls(spent, DQNAgent, "update", "update")
    time_calls(spent, EnvWorker, "step_wait", "env wait")
    time_calls(spent, InProcessEnv, "step_wait", "env wait")
    envs = [make_env(env_config) for _ in range(n_envs)]
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    rc0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    res = train(envs if n_envs > 1 else envs[0], cfg, steps, None, progress=False,
                overlap=overlap, device=device, log=lambda m: None)  # fmt: skip
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    rc1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    split = {k: round(v / wall, 3) for k, v in spent.items()}
    split["other"] = round(1 - sum(split.values()), 3)
    dev = res.agent.device
    return {
        "variant": variant,
        "n_envs": n_envs,
        "overlap": overlap if overlap is not None else n_envs > 1,
        "env": env_config,
        "device": str(dev),
        "gpu": torch.cuda.get_device_name(dev) if dev.type == "cuda" else None,
        "learning_starts": cfg.learning_starts,
        "steps": res.steps,
        "frames": res.frames,
        "updates": res.agent.updates,
        "updates_per_frame": round(res.agent.updates / max(res.frames, 1), 5),
        "episodes": len(res.episodes),
        "seconds": round(wall, 2),
        "frames_per_s": round(res.frames / wall, 1),
        "steps_per_s": round(res.steps / wall, 1),
        "share_of_wall_time": split,
        "user_s": round(r1.ru_utime - r0.ru_utime, 2),
        "system_s": round(r1.ru_stime - r0.ru_stime, 2),
        "workers_cpu_s": round((rc1.ru_utime + rc1.ru_stime) - (rc0.ru_utime + rc0.ru_stime), 2),
    }


def run_child(variant: str, a: argparse.Namespace) -> dict:
    cmd = [sys.executable, __file__, "--child", variant, "--steps", str(a.steps)]
    cmd += ["--learning-starts", str(a.learning_starts)] if a.learning_starts else []
    cmd += ["--device", a.device] if a.device else []
    out = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def summarize(runs: list[dict], names: list[str]) -> dict:
    """Median frames/s per variant and each over ``n1``'s.

    >>> summarize([{"variant": "n1", "frames_per_s": 100.0}, {"variant": "n2",
    ...            "frames_per_s": 170.0}], ["n1", "n2"])["speedup_vs_n1"]
    {'n1': 1.0, 'n2': 1.7}
    """
    fps = {n: statistics.median([x["frames_per_s"] for x in runs if x["variant"] == n])
           for n in names}  # fmt: skip
    out: dict = {"summary": "median env frames/s", "frames_per_s": fps}
    if "n1" in fps:
        out["speedup_vs_n1"] = {n: round(v / fps["n1"], 3) for n, v in fps.items()}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=8_000, help="agent steps (all envs) per run")
    p.add_argument("--rounds", type=int, default=1)
    p.add_argument("--variants", default="n1,n2", help=f"of {', '.join(VARIANTS)}")
    p.add_argument("--learning-starts", type=int, default=None,
                   help="override the recipe's (2000): a short smoke run updates too")  # fmt: skip
    p.add_argument("--device", default=None, help="the learner's torch device (default: auto)")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.child:
        print(json.dumps(child(a.child, a.steps, a.learning_starts, a.device)), flush=True)
        return 0
    names = a.variants.split(",")
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        p.error(f"unknown variants {unknown}; valid: {list(VARIANTS)}")
    head = {"cpu": cpu_model(), "lscpu": lscpu(), "cores_usable": len(os.sched_getaffinity(0)),
            "spec": str(SPEC.relative_to(ROOT)), "args": vars(a) | {"out": str(a.out)}}  # fmt: skip
    records = [head]
    print(json.dumps(head), flush=True)
    for r in range(a.rounds):
        for n in names:
            rec = run_child(n, a) | {"round": r}
            records.append(rec)
            print(json.dumps(rec), flush=True)
    summary = summarize(records[1:], names) | {"cpu": head["cpu"]}
    records.append(summary)
    print(json.dumps(summary), flush=True)
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(records, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
