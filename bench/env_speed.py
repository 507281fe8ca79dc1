"""Environment stepping speed: stock CarRacing-v3 vs FastCarRacing (and RobotNav-v0).

Stock and fast CarRacing are measured alternately (A B A B ...) in one process, on the
same fixed action sequence, so that background load affects both alike. Prints one JSON
object per measurement and a final summary JSON with the median fast/stock ratio.

    python bench/env_speed.py --steps 500 --rounds 3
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
    from dqnlib.fast_carracing import FastCarRacing, fast_path_status
except ImportError:  # run from a checkout without the package installed
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from dqnlib.fast_carracing import FastCarRacing, fast_path_status

from gymnasium.envs.box2d.car_racing import CarRacing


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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500, help="steps per measurement")
    parser.add_argument("--rounds", type=int, default=3, help="A/B rounds (stock, fast)")
    parser.add_argument("--seed", type=int, default=0, help="track and action seed")
    parser.add_argument(
        "--continuous", action="store_true", help="continuous actions (default: discrete)"
    )
    parser.add_argument("--no-robotnav", action="store_true", help="skip RobotNav-v0")
    args = parser.parse_args(argv)

    ok, reason = fast_path_status()
    if not ok:
        print(json.dumps({"warning": f"fast path disabled: {reason}"}), flush=True)

    kwargs = {"continuous": args.continuous}
    envs = {"stock": CarRacing(**kwargs), "fast": FastCarRacing(**kwargs)}
    actions = _actions(args.steps, args.seed, args.continuous)
    # Warm-up (font loading, first allocations) outside the timed region.
    for env in envs.values():
        _time_env(env, actions[:20], args.seed)

    rates: dict[str, list[float]] = {"stock": [], "fast": []}
    for r in range(args.rounds):
        for name, env in envs.items():
            seconds, resets = _time_env(env, actions, args.seed)
            rate = args.steps / seconds
            rates[name].append(rate)
            record = {
                "env": f"CarRacing-v3/{name}",
                "round": r,
                "steps": args.steps,
                "seconds": round(seconds, 4),
                "steps_per_s": round(rate, 1),
                "resets": resets,
            }
            print(json.dumps(record), flush=True)
    for env in envs.values():
        env.close()

    ratios = [f / s for f, s in zip(rates["fast"], rates["stock"], strict=True)]
    if not args.no_robotnav:
        print(json.dumps(_bench_robotnav(args.steps, args.seed)), flush=True)
    summary = {
        "summary": "CarRacing-v3 fast vs stock",
        "continuous": args.continuous,
        "rounds": args.rounds,
        "steps": args.steps,
        "stock_median_steps_per_s": round(statistics.median(rates["stock"]), 1),
        "fast_median_steps_per_s": round(statistics.median(rates["fast"]), 1),
        "median_ratio": round(statistics.median(ratios), 3),
        "fast_path_enabled": ok,
    }
    print(json.dumps(summary), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
