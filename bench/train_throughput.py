"""Training throughput on CarRacing-v3 (discrete pixels): dqnlib vs Stable-Baselines3 DQN.

Both systems train the same DQN on the same wrapped env (``dqnlib.carracing.make_carracing``:
grayscale 84x84, frame stack 4, action repeat 4, observations (4, 84, 84) uint8, Discrete(5))
with the same settings: Nature CNN (conv 32x8/4, 64x4/2, 64x3/1 -> 512 -> 5 Q-values), replay
50_000, batch 32, Adam lr 1e-4, Huber loss, grad-norm clip 10, gamma 0.99, one gradient step
every 4 agent steps once 1_000 transitions are stored, hard target sync every 1_000 agent
steps, epsilon linear 1.0 -> 0.05 over the whole budget, 1 env, CPU, ``--threads`` torch threads.

Each measurement runs in a fresh subprocess (so peak RSS is per system); each round runs
dqnlib then SB3 with the fast renderer (dqnlib's default, ``fast=True``), then dqnlib then SB3
with the stock Gymnasium renderer (``fast=False``), so each renderer sees A B A B. Prints one
JSON object per measurement (agent steps/s, env frames/s, gradient updates/s, peak RSS) and one
summary per renderer with the medians and the dqnlib / SB3 ratios.

Equal work: dqnlib updates when ``len(replay) >= learning_starts`` and ``step % 4 == 0``; SB3
when ``num_timesteps > learning_starts`` after each 4-step rollout. SB3 therefore gets
``learning_starts - 1`` so both make their first update with 1_000 transitions stored and both
make the same number of updates (checked: the summary reports both counts).

    python bench/train_throughput.py --steps 3000 --rounds 2 \
        --out bench/results/train_throughput.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SYSTEMS = ("dqnlib", "sb3")
RENDERERS = ("fast", "stock")

# The shared settings (dqnlib names; SB3's equivalents are mapped in run_sb3).
SETTINGS = {
    "buffer_size": 50_000,
    "learning_starts": 1_000,
    "batch_size": 32,
    "train_every": 4,
    "gradient_steps": 1,
    "target_update": 1_000,
    "lr": 1e-4,
    "gamma": 0.99,
    "eps_start": 1.0,
    "eps_end": 0.05,
    "grad_clip": 10.0,
    "hidden": (512,),
}
ENV_KWARGS = {
    "continuous": False,
    "frame_stack": 4,
    "action_repeat": 4,
    "grayscale": True,
    "resize": 84,
}


def _peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def _other_training() -> list[str]:
    """Command lines of dqnlib training processes running now (not paused): background load."""
    try:
        out = subprocess.run(
            ["pgrep", "-af", "dqnlib train"], capture_output=True, text=True, check=False
        ).stdout
    except FileNotFoundError:
        return []
    me = str(os.getpid())
    running = []
    for ln in out.splitlines():
        pid = ln.split(" ", 1)[0]
        if not ln or pid == me:
            continue
        try:  # a paused (SIGSTOP) process is not running: state T/t in /proc/PID/stat
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):
            continue  # gone
        if state not in ("T", "t"):
            running.append(ln[:200])
    return running


def _busy_processes(min_cpu: float = 10.0) -> list[str]:
    """Other processes that used >= min_cpu % of a core over their lifetime (background load)."""
    try:
        import psutil
    except ImportError:
        return []
    me = psutil.Process()
    mine = {me.pid, *(p.pid for p in me.parents())}
    out = []
    now = time.time()
    for p in psutil.process_iter(["pid", "cmdline", "cpu_times", "create_time"]):
        try:
            info = p.info
            if info["pid"] in mine or not info["cmdline"]:
                continue
            age = max(now - info["create_time"], 1e-3)
            cpu = 100.0 * (info["cpu_times"].user + info["cpu_times"].system) / age
            if cpu >= min_cpu:
                out.append(f"{info['pid']} {cpu:.0f}% {' '.join(info['cmdline'])[:120]}")
        except (psutil.Error, TypeError):
            continue
    return out


def _env_timer(env):
    """Wrap ``env`` (outermost, not an ObservationWrapper) to time step and reset."""
    import gymnasium as gym

    class EnvTimer(gym.Wrapper):
        def __init__(self, env):
            super().__init__(env)
            self.step_s = 0.0
            self.reset_s = 0.0
            self.resets = 0

        def step(self, action):
            t = time.perf_counter()
            out = self.env.step(action)
            self.step_s += time.perf_counter() - t
            return out

        def reset(self, **kwargs):
            t = time.perf_counter()
            out = self.env.reset(**kwargs)
            self.reset_s += time.perf_counter() - t
            self.resets += 1
            return out

    return EnvTimer(env)


def _cpu_snapshot() -> tuple[float, float] | None:
    """(busy seconds of all CPUs from /proc/stat, CPU seconds of this process)."""
    try:
        fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return None
    idle = fields[3] + fields[4]  # idle + iowait
    busy = (sum(fields[:8]) - idle) / os.sysconf("SC_CLK_TCK")
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return busy, ru.ru_utime + ru.ru_stime


def _n_params(module) -> int:
    return int(sum(p.numel() for p in module.parameters()))


def run_dqnlib(env, steps: int, seed: int) -> dict:
    from dqnlib.config import preset
    from dqnlib.train import find_frame_stack, train

    cfg = preset("dqn", seed=seed, eps_decay_steps=steps, **SETTINGS)
    t0 = time.perf_counter()
    result = train(env, cfg, steps, run_dir=None, progress=False, device="cpu", log=lambda *a: 0)
    seconds = time.perf_counter() - t0
    agent = result.agent
    return {
        "seconds": seconds,
        "steps": result.steps,
        "frames": result.frames,
        "updates": agent.updates,
        "episodes": len(result.episodes),
        "n_params": _n_params(agent.online),
        "replay": "FrameReplayBuffer" if find_frame_stack(env) is not None else "ReplayBuffer",
    }


def _same_tracks(env, seed: int):
    """Reset k (k = 0, 1, ...) with dqnlib's training seed of episode k, whatever SB3 passes.

    dqnlib resets episode e with ``episode_seed(seed, e)``; SB3 seeds only its first reset.
    With this wrapper SB3 drives the same sequence of CarRacing tracks as dqnlib.
    """
    import gymnasium as gym

    from dqnlib.train import episode_seed

    class SameTracks(gym.Wrapper):
        def __init__(self, env, seed: int):
            super().__init__(env)
            self.base_seed = seed
            self.k = 0

        def reset(self, *, seed=None, options=None):
            out = self.env.reset(seed=episode_seed(self.base_seed, self.k), options=options)
            self.k += 1
            return out

    return SameTracks(env, seed)


def run_sb3(env, steps: int, seed: int, same_tracks: bool = False) -> dict:
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback

    class FrameCounter(BaseCallback):
        def __init__(self):
            super().__init__()
            self.frames = 0
            self.episodes = 0

        def _on_step(self) -> bool:
            for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
                self.frames += int(info.get("frames", 1))
                self.episodes += int(done)
            return True

    s = SETTINGS
    if same_tracks:
        env = _same_tracks(env, seed)
    t0 = time.perf_counter()
    model = DQN(
        "CnnPolicy",
        env,
        learning_rate=s["lr"],
        buffer_size=s["buffer_size"],
        # SB3 trains when num_timesteps > learning_starts: -1 gives dqnlib's first update.
        learning_starts=s["learning_starts"] - 1,
        batch_size=s["batch_size"],
        tau=1.0,
        gamma=s["gamma"],
        train_freq=s["train_every"],
        gradient_steps=s["gradient_steps"],
        target_update_interval=s["target_update"],
        exploration_fraction=1.0,
        exploration_initial_eps=s["eps_start"],
        exploration_final_eps=s["eps_end"],
        max_grad_norm=s["grad_clip"],
        optimize_memory_usage=False,
        replay_buffer_kwargs={"handle_timeout_termination": True},
        policy_kwargs={"net_arch": []},  # NatureCNN(512) -> Linear(512, 5), SB3's CnnPolicy default
        device="cpu",
        seed=seed,
        verbose=0,
    )
    counter = FrameCounter()
    model.learn(total_timesteps=steps, callback=counter, progress_bar=False)
    seconds = time.perf_counter() - t0
    venv = model.get_env()
    wrappers = []
    e = venv
    while e is not None:
        wrappers.append(type(e).__name__)
        e = getattr(e, "venv", None)
    return {
        "seconds": seconds,
        "steps": int(model.num_timesteps),
        "frames": counter.frames,
        "updates": int(model._n_updates),
        "episodes": counter.episodes,
        "n_params": _n_params(model.q_net),
        "vec_env": wrappers,
        "policy_obs_shape": list(model.observation_space.shape),
        "replay": type(model.replay_buffer).__name__,
    }


PROFILE_GROUPS = (
    # (group, substrings of the file name or of a built-in's name), first match wins
    ("env: pygame drawing/scaling", ("pygame",)),
    ("env: Box2D physics", ("Box2D", "box2d/car_dynamics")),
    ("env: CarRacing Python (stock or fast renderer)", ("box2d/car_racing", "fast_carracing")),
    ("env: wrappers (gray, resize, repeat, stack)", ("gymnasium/wrappers", "dqnlib/wrappers")),
    ("torch: backward", ("run_backward",)),
    ("torch: conv/linear forward", ("conv2d", "_nn.linear", "addmm")),
    ("torch: optimizer", ("torch/optim", "sqrt", "addcdiv", "lerp", "_foreach")),
    ("torch: other", ("torch",)),
    ("SB3 (loop, buffers, vec env, logger)", ("stable_baselines3",)),
    ("dqnlib (loop, agent, replay)", ("dqnlib/",)),
    ("numpy", ("numpy",)),
)


def _profile_summary(stats) -> dict:
    """Own (tottime) seconds per group of functions, and the top 15 functions."""
    groups: dict[str, float] = {}
    rows = []
    for (file, line, func), (_cc, _nc, tt, _ct, _callers) in stats.stats.items():
        name = f"{file}:{line}({func})" if file != "~" else func
        group = next(
            (g for g, keys in PROFILE_GROUPS if any(k in name for k in keys)), "other (python)"
        )
        groups[group] = groups.get(group, 0.0) + tt
        rows.append((tt, name))
    total = sum(groups.values())
    rows.sort(reverse=True)
    return {
        "total_s": round(total, 3),
        "groups_s": {g: round(t, 3) for g, t in sorted(groups.items(), key=lambda kv: -kv[1])},
        "top": [[round(t, 3), n.replace(str(ROOT), ".")[-110:]] for t, n in rows[:15]],
    }


def child(args) -> int:
    """One measurement: build the env, train, print one JSON object."""
    import numpy as np
    import torch

    torch.set_num_threads(args.threads)
    sys.path.insert(0, str(ROOT))
    from dqnlib.carracing import make_carracing

    # "fast": dqnlib's default env (fast renderer, only observed frames rendered); "stock": the
    # stock Gymnasium renderer drawing every frame.
    fast = args.renderer == "fast"
    env = make_carracing(fast=fast, render_skip=fast, **ENV_KWARGS)
    obs_space = env.observation_space
    assert obs_space.shape == (4, 84, 84) and obs_space.dtype == np.uint8, obs_space
    from dqnlib.fast_carracing import FastCarRacing

    base = env.unwrapped
    is_fast = isinstance(base, FastCarRacing)
    # Warm-up outside the timed region, alike for both systems: torch imports torch._dynamo
    # lazily on the first optimizer (seconds), the first reset initialises pygame and the font.
    w = torch.zeros(1, requires_grad=True)
    opt = torch.optim.Adam([w])
    w.sum().backward()
    opt.step()
    env.reset(seed=args.seed)
    env.step(0)
    env = _env_timer(env)
    load_before = os.getloadavg()[0]
    cpu0 = _cpu_snapshot()
    others = _other_training()
    if args.profile:
        import cProfile
        import pstats

        prof = cProfile.Profile()
        prof.enable()
    if args.child == "dqnlib":
        rec = run_dqnlib(env, args.steps, args.seed)
    else:
        rec = run_sb3(env, args.steps, args.seed, same_tracks=args.same_tracks)
    cpu1 = _cpu_snapshot()
    profile = None
    if args.profile:
        prof.disable()
        pstats.Stats(prof, stream=sys.stderr).sort_stats("cumulative").print_stats(40)
        pstats.Stats(prof, stream=sys.stderr).sort_stats("tottime").print_stats(25)
        profile = _profile_summary(pstats.Stats(prof))
    env.close()
    sec = rec.pop("seconds")
    env_s = env.step_s + env.reset_s
    if cpu0 and cpu1:  # (approximate: the timed region is slightly shorter than this span)
        own_cores = (cpu1[1] - cpu0[1]) / sec
        other_cores = max(0.0, (cpu1[0] - cpu0[0]) / sec - own_cores)
    else:
        own_cores = other_cores = None
    out = {
        "system": args.child,
        "renderer": args.renderer,
        "env_class": type(base).__name__,
        "fast_path": is_fast,
        "threads": torch.get_num_threads(),
        "same_tracks": bool(args.same_tracks) or args.child == "dqnlib",
        "seconds": round(sec, 3),
        "steps_per_s": round(rec["steps"] / sec, 2),
        "frames_per_s": round(rec["frames"] / sec, 2),
        "updates_per_s": round(rec["updates"] / sec, 2),
        "peak_rss_mib": round(_peak_rss_mib(), 1),
        "env_step_s": round(env.step_s, 3),
        "env_reset_s": round(env.reset_s, 3),
        "env_resets": env.resets,
        "env_fraction": round(env_s / sec, 4),
        "non_env_s": round(sec - env_s, 3),
        **rec,
        "own_cores": None if own_cores is None else round(own_cores, 3),
        "other_cores": None if other_cores is None else round(other_cores, 3),
        "loadavg_1m_before": round(load_before, 2),
        "loadavg_1m_after": round(os.getloadavg()[0], 2),
        "other_training": sorted(set(others) | set(_other_training())),
        "busy_processes_after": _busy_processes(),
    }
    if profile is not None:
        out["profile"] = profile
    print(json.dumps(out), flush=True)
    return 0


def _deadline(hhmm: str | None) -> float:
    """Epoch seconds of the next HH:MM UTC (inf for None)."""
    if not hhmm:
        return float("inf")
    import datetime as dt

    h, m = (int(x) for x in hhmm.split(":"))
    now = dt.datetime.now(dt.UTC)
    t = now.replace(hour=h, minute=m, second=0, microsecond=0)
    return t.timestamp() if t > now else (t + dt.timedelta(days=1)).timestamp()


def _wait_idle(deadline: float, poll_s: float = 60.0) -> float:
    """Sleep while a ``dqnlib train`` process runs, until ``deadline``; seconds waited."""
    t0 = time.time()
    if _other_training():  # another session may pause its training once we start: re-check
        time.sleep(5.0)
    while _other_training() and time.time() < deadline:
        time.sleep(min(poll_s, max(1.0, deadline - time.time())))
    return time.time() - t0


def _disturbed(rec: dict, max_other_cores: float | None) -> str | None:
    """Why a run was disturbed by background load, or None."""
    if rec.get("other_training"):
        return "a dqnlib training process ran during the run"
    oc = rec.get("other_cores")
    if max_other_cores is not None and oc is not None and oc > max_other_cores:
        return f"other processes used {oc:.2f} cores (> {max_other_cores})"
    return None


def _machine() -> dict:
    import gymnasium
    import stable_baselines3
    import torch

    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "nproc": os.cpu_count(),
        "affinity_cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "cpu_model": model,
        "python": platform.python_version(),
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "stable_baselines3": stable_baselines3.__version__,
    }


def _median(xs: list[float]) -> float:
    return round(statistics.median(xs), 2)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="agent steps per run")
    parser.add_argument("--rounds", type=int, default=2, help="A/B rounds per renderer")
    parser.add_argument("--threads", type=int, default=2, help="torch threads (both systems)")
    parser.add_argument("--seed", type=int, default=0, help="seed of both systems")
    parser.add_argument(
        "--renderers", nargs="+", choices=RENDERERS, default=list(RENDERERS), help="renderers"
    )
    parser.add_argument(
        "--systems", nargs="+", choices=SYSTEMS, default=list(SYSTEMS), help="systems, in order"
    )
    parser.add_argument(
        "--learning-starts",
        type=int,
        default=SETTINGS["learning_starts"],
        help="transitions stored before the first update (lower it only for smoke tests)",
    )
    parser.add_argument(
        "--same-tracks",
        action="store_true",
        help="SB3 resets episode k with dqnlib's seed of episode k (same track sequence)",
    )
    parser.add_argument(
        "--wait-idle",
        action="store_true",
        help="before each run, wait (polling every 60 s) while a 'dqnlib train' process runs",
    )
    parser.add_argument(
        "--deadline",
        default=None,
        help="HH:MM UTC: stop waiting and stop redoing disturbed runs after this time",
    )
    parser.add_argument(
        "--max-other-cores",
        type=float,
        default=None,
        help="redo a run if other processes used more cores than this during it",
    )
    parser.add_argument(
        "--stop-by", default=None, help="HH:MM UTC: start no run after this time (skip the rest)"
    )
    parser.add_argument(
        "--max-attempts", type=int, default=3, help="attempts per measurement (redo disturbed)"
    )
    parser.add_argument("--out", type=Path, default=None, help="also write all records here")
    parser.add_argument("--child", choices=SYSTEMS, help=argparse.SUPPRESS)
    parser.add_argument("--renderer", choices=RENDERERS, default="fast", help=argparse.SUPPRESS)
    parser.add_argument(
        "--profile", action="store_true", help="(with --child) cProfile the run to stderr"
    )
    args = parser.parse_args(argv)
    if args.steps % SETTINGS["train_every"]:
        parser.error(f"--steps must be a multiple of train_every ({SETTINGS['train_every']})")
    SETTINGS["learning_starts"] = args.learning_starts
    if args.child:
        return child(args)

    machine = _machine()
    records: list[dict] = []

    def emit(rec: dict) -> None:
        records.append(rec)
        print(json.dumps(rec), flush=True)

    deadline = _deadline(args.deadline)
    emit({"machine": machine, "args": vars(args) | {"out": str(args.out)}, "settings": SETTINGS})
    runs: dict[tuple[str, str], list[dict]] = {}
    stop_by = _deadline(args.stop_by)
    for r in range(args.rounds):
        for renderer in args.renderers:
            for system in args.systems:
                if time.time() >= stop_by:
                    emit({"skipped": f"{system}/{renderer} round {r}: --stop-by {args.stop_by}"})
                    continue
                cmd = [
                    sys.executable,
                    str(Path(__file__).resolve()),
                    "--child",
                    system,
                    "--renderer",
                    renderer,
                    "--steps",
                    str(args.steps),
                    "--threads",
                    str(args.threads),
                    "--seed",
                    str(args.seed),
                    "--learning-starts",
                    str(args.learning_starts),
                ] + (["--same-tracks"] if args.same_tracks else [])
                for attempt in range(1, args.max_attempts + 1):
                    waited = _wait_idle(deadline) if args.wait_idle else 0.0
                    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
                    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
                    if proc.returncode != 0 or not lines:
                        sys.stderr.write(proc.stderr)
                        raise SystemExit(f"child {system}/{renderer} failed (rc {proc.returncode})")
                    rec = json.loads(lines[-1]) | {
                        "round": r,
                        "attempt": attempt,
                        "waited_s": round(waited, 1),
                    }
                    why = _disturbed(rec, args.max_other_cores)
                    if why and attempt < args.max_attempts and time.time() < deadline:
                        emit(rec | {"discarded": why})
                        continue
                    if why:
                        rec["disturbed"] = why
                    break
                runs.setdefault((system, renderer), []).append(rec)
                emit(rec)

    for renderer in args.renderers:
        summ: dict = {"summary": f"train throughput, renderer={renderer}", "renderer": renderer}
        for system in args.systems:
            rs = runs.get((system, renderer), [])
            for key in ("steps_per_s", "frames_per_s", "updates_per_s", "peak_rss_mib"):
                summ[f"{system}_median_{key}"] = _median([x[key] for x in rs])
            summ[f"{system}_updates"] = sorted({x["updates"] for x in rs})
        if set(args.systems) == set(SYSTEMS):
            for key in ("steps_per_s", "frames_per_s", "updates_per_s", "peak_rss_mib"):
                den = summ[f"sb3_median_{key}"]
                summ[f"ratio_{key}"] = round(summ[f"dqnlib_median_{key}"] / den, 3) if den else None
            summ["equal_updates"] = summ["dqnlib_updates"] == summ["sb3_updates"]
        emit(summ)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"bench": "train_throughput", "records": records}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
