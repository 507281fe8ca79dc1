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


VALIDATION_SEED_BASE = 2 * 10**9
"""Validation seeds (choosing the policy during training) start here: disjoint from training
seeds (below 10**9 for seeds < 10_000) and from the test seeds at ``EVAL_SEED_BASE``."""


def validation_seeds(n: int) -> list[int]:
    """The ``n`` fixed validation seeds.

    >>> validation_seeds(2)
    [2000000000, 2000000001]
    """
    return [VALIDATION_SEED_BASE + i for i in range(n)]


def validation_score(mean: float, success: float, select: str) -> float:
    """What ranks validated policies: the mean return ('return'), or ('success') the share of
    goals first, the mean return (bounded far below 1e6) breaking ties."""
    return mean if select == "return" else success * 1e6 + mean


class Validation:
    """Greedy episodes on fixed validation seeds every ``every`` agent steps, during training.

    Besides the returns it logs what shows over- or underestimation (van Hasselt et al., 2016):
    the online net's max_a Q(s0, a) at each episode start against the discounted return that the
    greedy policy then obtained from s0 (rewards per decision, discounted by ``gamma``), and the
    mean of max_a Q(s, a) over all visited states.

    Args:
        env_fn: builds the validation env (kept for all validations).
        seeds: one greedy episode per seed each time (see :func:`validation_seeds`).
        every: agent steps between validations (run at the next episode end).
        gamma: the discount of the discounted return (the agent's gamma).
        select: what makes a validated policy the best so far (its ``score``): ``"return"``,
            the mean return; ``"success"``, the share of episodes that end with
            ``info["is_success"]`` (the robot's goal), ties broken by the mean return.
    """

    FIELDS = ("steps", "frames", "mean", "min", "max", "q_start", "g_start", "mean_max_q",
              "wall_time")  # fmt: skip
    SELECT = ("return", "success")

    def __init__(self, env_fn: Callable[[], gym.Env], seeds: Sequence[int], every: int,
                 gamma: float, select: str = "return"):  # fmt: skip
        if not (isinstance(every, int) and every >= 1):
            raise ValueError(f"validation every={every!r} must be an integer >= 1")
        if not seeds:
            raise ValueError("validation needs at least one seed")
        if select not in self.SELECT:
            raise ValueError(f"validation select={select!r} is not allowed: use {self.SELECT}")
        self.env_fn, self.seeds, self.every, self.gamma = env_fn, list(seeds), every, gamma
        self.select = select
        if select == "success":  # its own column (the files of 'return' runs keep their layout)
            self.FIELDS = (*Validation.FIELDS[:-1], "success", "wall_time")
        self._env: gym.Env | None = None

    def __call__(self, q_values: Callable[[Any], np.ndarray]) -> dict[str, Any]:
        """Play the validation episodes greedily with ``q_values(obs) -> Q(s, .)``."""
        if self._env is None:
            self._env = self.env_fn()
        env = self._env
        returns, q_start, g_start, max_q, wins = [], [], [], [], []
        for seed in self.seeds:
            obs, info = env.reset(seed=int(seed))
            total, disc, k, done = 0.0, 0.0, 0, False
            while not done:
                q = q_values(obs)
                if k == 0:
                    q_start.append(float(np.max(q)))
                max_q.append(float(np.max(q)))
                obs, reward, terminated, truncated, info = env.step(int(np.argmax(q)))
                total += float(reward)
                disc += self.gamma**k * float(reward)
                k += 1
                done = terminated or truncated
            returns.append(total)
            g_start.append(disc)
            wins.append(bool(info.get("is_success", False)))
        mean, success = float(np.mean(returns)), float(np.mean(wins))
        score = self.score(mean, success)
        return {
            "returns": returns,
            "score": score,
            "success": success,
            "mean": mean,
            "min": float(np.min(returns)),
            "max": float(np.max(returns)),
            "q_start": float(np.mean(q_start)),
            "g_start": float(np.mean(g_start)),
            "mean_max_q": float(np.mean(max_q)),
        }

    def score(self, mean: float, success: float) -> float:
        """What ranks this validation's policies: :func:`validation_score` by ``select``."""
        return validation_score(mean, success, self.select)

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env = None
