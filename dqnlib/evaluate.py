"""Evaluate a policy on given seeds: per-episode returns and lengths, deterministic per seed.

>>> import gymnasium as gym
>>> res = evaluate(lambda obs: 0, lambda: gym.make("CartPole-v1"), seeds=[1, 2])
>>> res["lengths"], res["seeds"]
([10, 9], [1, 2])
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

EVAL_SEED_BASE = 10**9
"""Evaluation seeds start here; training seeds (seed * 100_000 + episode) stay far below."""


def eval_seeds(n: int, offset: int = 0) -> list[int]:
    """``n`` held-out seeds, disjoint from training seeds.

    >>> eval_seeds(3, offset=10)
    [1000000010, 1000000011, 1000000012]
    """
    return [EVAL_SEED_BASE + offset + i for i in range(n)]


def evaluate(
    policy: Any,
    env_fn: Callable[[], gym.Env],
    seeds: Sequence[int],
    epsilon: float = 0.0,
    progress: bool = False,
    record: Callable[[gym.Env, Any, dict], None] | None = None,
) -> dict[str, Any]:
    """Run one episode per seed and return ``{"seeds", "returns", "lengths", "mean", "std"}``.

    Args:
        policy: an object with ``act(obs) -> int`` (e.g. :class:`dqnlib.runs.GreedyPolicy`) or a
            callable ``obs -> action``.
        env_fn: builds the env (once; each episode resets it with its seed).
        seeds: one episode per seed.
        epsilon: probability of a uniformly random action (from an RNG seeded by the episode's
            seed, so results stay deterministic).
        progress: show a tqdm bar over episodes.
        record: optional ``record(env, obs, info)`` hook called after reset and after each step.
    """
    act = policy.act if hasattr(policy, "act") else policy
    env = env_fn()
    returns, lengths = [], []
    try:
        for seed in tqdm(list(seeds), disable=not progress, unit="ep"):
            rng = np.random.default_rng(seed)
            obs, info = env.reset(seed=int(seed))
            if record:
                record(env, obs, info)
            total, n, done = 0.0, 0, False
            while not done:
                if epsilon > 0.0 and rng.random() < epsilon:
                    action = int(rng.integers(env.action_space.n))
                else:
                    action = act(obs)
                obs, reward, terminated, truncated, info = env.step(action)
                if record:
                    record(env, obs, info)
                total += float(reward)
                n += 1
                done = terminated or truncated
            returns.append(total)
            lengths.append(n)
    finally:
        env.close()
    return {
        "seeds": [int(s) for s in seeds],
        "returns": returns,
        "lengths": lengths,
        "mean": float(np.mean(returns)) if returns else float("nan"),
        "std": float(np.std(returns)) if returns else float("nan"),
    }
