"""Steps per second of RobotNav-v0 (random actions, reset on episode end).

Prints one JSON object per (mode, scenario):

    python bench/robotnav_speed.py --steps 20000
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


def measure(mode: str, scenario: str, steps: int, seed: int) -> dict:
    env = gym.make(robotnav_env.ENV_ID, mode=mode, scenario=scenario, random_start_goal=True)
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
    return {
        "env": robotnav_env.ENV_ID,
        "mode": mode,
        "scenario": scenario,
        "steps": steps,
        "episodes": episodes,
        "seconds": round(elapsed, 4),
        "steps_per_s": round(steps / elapsed, 1),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--modes", nargs="+", default=["PoseOnly", "PoseAndLocalMapInline"])
    parser.add_argument("--scenarios", nargs="+", default=["empty", "obstacles"])
    args = parser.parse_args(argv)
    for mode in args.modes:
        for scenario in args.scenarios:
            print(json.dumps(measure(mode, scenario, args.steps, args.seed)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
