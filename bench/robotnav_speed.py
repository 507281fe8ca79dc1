"""Steps per second of RobotNav-v0 (random actions, reset on episode end), one core.

Prints one JSON object per (mode, scenario), with the goal it is held to (PoseOnly >= 20k
steps/s, with a local map >= 10k) and whether it is met:

    python bench/robotnav_speed.py --steps 20000 [--actions rotate] [--frame robot]

Resets sample random winnable start/goal pairs, so their cost is included.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402

import robotnav_env  # noqa: E402

GOALS = {"PoseOnly": 20_000, "PoseAndLocalMapInline": 10_000, "PoseAndLocalMap2D": 10_000}
"""Steps per second each mode must reach on one core."""


def measure(
    mode: str, scenario: str, steps: int, seed: int, actions: str = "default", frame="world"
) -> dict:
    kwargs = {} if actions == "default" else {"actions": actions}
    if frame != "world":
        kwargs["frame"] = frame
    env = gym.make(
        robotnav_env.ENV_ID, mode=mode, scenario=scenario, random_start_goal=True, **kwargs
    )
    env.action_space.seed(seed)
    env.reset(seed=seed)
    episodes = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            episodes += 1
            env.reset()
    elapsed = time.perf_counter() - t0
    env.close()
    rate = steps / elapsed
    out = {
        "env": robotnav_env.ENV_ID,
        "mode": mode,
        "scenario": scenario,
        "steps": steps,
        "episodes": episodes,
        "seconds": round(elapsed, 4),
        "steps_per_s": round(rate, 1),
    }
    out.update(kwargs)
    if mode in GOALS:
        out["goal_steps_per_s"] = GOALS[mode]
        out["meets_goal"] = rate >= GOALS[mode]
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--modes", nargs="+", default=["PoseOnly", "PoseAndLocalMapInline"])
    parser.add_argument("--scenarios", nargs="+", default=["empty", "obstacles"])
    parser.add_argument("--actions", default="default", help="'default', 'rotate'")
    parser.add_argument("--frame", default="world", help="'world' (default) or 'robot'")
    args = parser.parse_args(argv)
    for mode in args.modes:
        for scenario in args.scenarios:
            res = measure(mode, scenario, args.steps, args.seed, args.actions, args.frame)
            print(json.dumps(res), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
