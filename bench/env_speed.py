"""Environment stepping speed: stock CarRacing-v3 vs FastCarRacing, each with and without
render skipping (only the frames the agent sees are rendered), and RobotNav-v0.

Each variant is the full ``make_carracing`` stack (action repeat, grayscale, resize, frame
stack). They are measured alternately (A B C D A B C D ...) in one process, on the same fixed
action sequence, so that background load affects all alike. Prints one JSON object per
measurement and a final summary JSON with the median env frames/s and ratios to stock.

    python bench/env_speed.py --steps 300 --rounds 3 --repeat 4
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

try:
    from dqnlib.fast_carracing import fast_path_status
except ImportError:  # run from a checkout without the package installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from dqnlib.fast_carracing import fast_path_status


def _actions(n: int, seed: int, continuous: bool) -> list:
    rng = np.random.default_rng(seed)
    if continuous:
        steer = rng.uniform(-1.0, 1.0, size=n)
        gas = rng.uniform(0.0, 1.0, size=n)
        brake = rng.uniform(0.0, 0.3, size=n)
        return [np.array(a, dtype=np.float32) for a in zip(steer, gas, brake, strict=True)]
    # Discrete: mostly gas so the car moves along/off the track like a learning agent.
    return [int(a) for a in rng.choice(5, size=n, p=[0.15, 0.2, 0.2, 0.35, 0.1])]


def _time_env(env, actions, seed: int) -> tuple[float, int]:
    """Seconds for len(actions) steps (resets on episode end are included)."""
    env.reset(seed=seed)
    resets = 0
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
            resets += 1
    return time.perf_counter() - t0, resets


def _bench_robotnav(steps: int, seed: int) -> dict:
    try:
        import gymnasium as gym

        import robotnav_env  # noqa: F401  (registers RobotNav-v0 if available)

        if "RobotNav-v0" not in gym.registry:
            return {"env": "RobotNav-v0", "skipped": "robotnav_env does not register RobotNav-v0"}
        env = gym.make("RobotNav-v0")
        env.action_space.seed(seed)
        actions = [env.action_space.sample() for _ in range(steps)]
        seconds, resets = _time_env(env, actions, seed)
        env.close()
        return {
            "env": "RobotNav-v0",
            "steps": steps,
            "seconds": round(seconds, 4),
            "steps_per_s": round(steps / seconds, 1),
            "resets": resets,
        }
    except Exception as exc:  # another engineer's module: never fail the bench on it
        return {"env": "RobotNav-v0", "skipped": f"{type(exc).__name__}: {exc}"}


VARIANTS = {
    "stock": {"fast": False, "render_skip": False},
    "stock+skip": {"fast": False, "render_skip": True},
    "fast": {"fast": True, "render_skip": False},
    "fast+skip": {"fast": True, "render_skip": True},
}


def cpu_model() -> str:
    """The CPU's model name (results are compared only within one run on one CPU)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine()


def _time_frames(env, actions, seed: int) -> tuple[float, int, int]:
    """Seconds and env frames for len(actions) decisions (resets included)."""
    env.reset(seed=seed)
    frames = resets = 0
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, info = env.step(a)
        frames += int(info.get("frames", 1))
        if terminated or truncated:
            env.reset(seed=seed + resets + 1)
            resets += 1
    return time.perf_counter() - t0, frames, resets


def main(argv: list[str] | None = None) -> int:
    from dqnlib.carracing import make_carracing

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300, help="decisions per measurement")
    parser.add_argument("--rounds", type=int, default=3, help="A/B/C/D rounds")
    parser.add_argument("--repeat", type=int, default=4, help="action repeat K")
    parser.add_argument("--seed", type=int, default=0, help="track and action seed")
    parser.add_argument(
        "--continuous", action="store_true", help="continuous actions (default: discrete)"
    )
    parser.add_argument("--no-robotnav", action="store_true", help="skip RobotNav-v0")
    args = parser.parse_args(argv)

    ok, reason = fast_path_status()
    if not ok:
        print(json.dumps({"warning": f"fast path disabled: {reason}"}), flush=True)

    common = {"continuous": args.continuous, "action_repeat": args.repeat}
    envs = {name: make_carracing(**common, **kw) for name, kw in VARIANTS.items()}
    n_actions = envs["stock"].action_space.n
    rng = np.random.default_rng(args.seed)
    actions = [int(a) for a in rng.choice(n_actions, size=args.steps)]
    if not args.continuous:  # mostly gas, so the car moves along/off the track like an agent
        actions = [int(a) for a in rng.choice(5, size=args.steps, p=[0.15, 0.2, 0.2, 0.35, 0.1])]
    for env in envs.values():  # warm-up (fonts, first allocations) outside the timed region
        _time_frames(env, actions[:20], args.seed)

    rates: dict[str, list[float]] = {name: [] for name in envs}
    for r in range(args.rounds):
        for name, env in envs.items():
            seconds, frames, resets = _time_frames(env, actions, args.seed)
            rates[name].append(frames / seconds)
            record = {
                "env": f"CarRacing-v3/{name}",
                "round": r,
                "decisions": args.steps,
                "frames": frames,
                "seconds": round(seconds, 4),
                "frames_per_s": round(frames / seconds, 1),
                "resets": resets,
            }
            print(json.dumps(record), flush=True)
    for env in envs.values():
        env.close()

    if not args.no_robotnav:
        print(json.dumps(_bench_robotnav(args.steps, args.seed)), flush=True)
    med = {name: statistics.median(v) for name, v in rates.items()}
    ratio = {
        name: round(statistics.median([a / b for a, b in zip(v, rates["stock"], strict=True)]), 3)
        for name, v in rates.items()
    }
    summary = {
        "summary": f"CarRacing-v3 env frames/s at action repeat {args.repeat} (full wrapper stack)",
        "cpu": cpu_model(),
        "continuous": args.continuous,
        "rounds": args.rounds,
        "decisions": args.steps,
        "median_frames_per_s": {k: round(v, 1) for k, v in med.items()},
        "median_ratio_to_stock": ratio,
        "goal_fast_skip_vs_stock": 8.0,
        "fast_path_enabled": ok,
    }
    print(json.dumps(summary), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
