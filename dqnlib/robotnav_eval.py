"""RobotNav evaluation: success / collision / timeout rates, and trajectories to draw.

Every episode ends in exactly one of three outcomes: ``"success"`` (goal reached,
``info["is_success"]``), ``"collision"`` (hit a wall or obstacle, ``info["collision"]``) or
``"timeout"`` (the 500-step TimeLimit truncated it). :func:`evaluate_rates` runs one greedy
episode per seed (random start/goal when the env samples them), :func:`evaluate_run` evaluates a
run directory (its best and final policies) on held-out seeds and on the scenario's default
start/goal and writes ``eval.json``.

A policy that always drives straight ahead reaches the goal from the default start of the empty
scenario (it faces the goal), and hits the left wall when it starts facing it:

>>> ev = evaluate_rates(lambda obs: 0, {"name": "robotnav", "scenario": "empty"}, seeds=[0])
>>> ev["outcomes"], ev["success_rate"], ev["lengths"]
(['success'], 1.0, [95])
>>> wall = {"start": (1.0, 5.0, 3.14159), "goal": (8.0, 5.0)}
>>> ev = evaluate_rates(lambda obs: 0, {"name": "robotnav"}, seeds=[0], options=wall)
>>> ev["outcomes"], ev["collision_rate"], ev["lengths"]
(['collision'], 1.0, [8])
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from .envs import make_env
from .evaluate import eval_seeds

OUTCOMES = ("success", "collision", "timeout")
"""The three ways a RobotNav episode ends."""


def outcome(info: Mapping[str, Any], terminated: bool, truncated: bool) -> str:
    """``"success"``, ``"collision"`` or ``"timeout"`` from the last step of an episode.

    >>> outcome({"is_success": False, "collision": True}, True, False)
    'collision'
    >>> outcome({"is_success": False, "collision": False}, False, True)
    'timeout'
    """
    if info.get("is_success"):
        return "success"
    if info.get("collision"):
        return "collision"
    if truncated or not terminated:
        return "timeout"
    raise ValueError(f"episode terminated without success or collision: {dict(info)}")


def _act_fn(policy: Any) -> Callable[[np.ndarray], int]:
    return policy.act if hasattr(policy, "act") else policy


def _env_fn(env: Mapping[str, Any] | Callable[[], gym.Env]) -> Callable[[], gym.Env]:
    if callable(env):
        return env
    cfg = dict(env)
    return lambda: make_env(cfg)


def run_episode(
    policy: Any,
    env: gym.Env,
    seed: int | None = None,
    options: Mapping[str, Any] | None = None,
    frames: bool = False,
) -> dict[str, Any]:
    """One greedy episode on an existing env.

    Returns ``{"outcome", "return", "steps", "poses", "start", "goal"}`` (``poses``: the reset
    pose then the pose after every step, as ``(x, y, theta)``), plus ``"frames"`` (RGB arrays of
    the unwrapped env's ``render_frame()``, reset included) when ``frames`` is true.
    """
    act = _act_fn(policy)
    obs, info = env.reset(seed=seed, options=dict(options) if options else None)
    poses = [tuple(info["pose"])]
    shots = [env.unwrapped.render_frame()] if frames else None
    total, n, done = 0.0, 0, False
    terminated = truncated = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(act(obs))
        total += float(reward)
        n += 1
        poses.append(tuple(info["pose"]))
        if frames:
            shots.append(env.unwrapped.render_frame())
        done = terminated or truncated
    out = {
        "outcome": outcome(info, terminated, truncated),
        "return": total,
        "steps": n,
        "poses": poses,
        "start": poses[0],
        "goal": tuple(info["goal"]),
    }
    if frames:
        out["frames"] = shots
    return out


def summarize(outcomes: Sequence[str], returns: Sequence[float], lengths: Sequence[int]) -> dict:
    """Rates of each outcome, mean/std return and mean steps of a list of episodes.

    >>> s = summarize(["success", "timeout"], [90.0, -30.0], [100, 500])
    >>> s["success_rate"], s["timeout_rate"], s["mean_return"], s["mean_steps"]
    (0.5, 0.5, 30.0, 300.0)
    """
    n = len(outcomes)
    out: dict[str, Any] = {"n": n}
    for kind in OUTCOMES:
        out[f"{kind}_rate"] = sum(o == kind for o in outcomes) / n if n else float("nan")
    out["mean_return"] = float(np.mean(returns)) if n else float("nan")
    out["std_return"] = float(np.std(returns)) if n else float("nan")
    out["mean_steps"] = float(np.mean(lengths)) if n else float("nan")
    return out


def evaluate_rates(
    policy: Any,
    env: Mapping[str, Any] | Callable[[], gym.Env],
    seeds: Iterable[int],
    options: Mapping[str, Any] | None = None,
    keep_poses: bool = False,
) -> dict[str, Any]:
    """One greedy episode per seed: outcome rates, returns and lengths.

    Args:
        policy: ``act(obs) -> int`` object (e.g. :class:`dqnlib.runs.GreedyPolicy`) or callable.
        env: an env-config dict (as in a run's config.json, see :func:`dqnlib.envs.make_env`) or a
            function building the env (built once, reset with each seed).
        seeds: reset seeds; with ``random_start_goal`` each seed draws its own start/goal pair.
        options: reset options for every episode, e.g. ``{"random": False}`` for the default
            start/goal or ``{"start": ..., "goal": ...}``.
        keep_poses: also return every episode's ``start``/``goal`` and its ``poses``.

    Returns the :func:`summarize` fields plus ``seeds``, ``outcomes``, ``returns``,
    ``lengths``, ``starts`` and ``goals`` (and ``poses`` if asked), one entry per episode.
    """
    seeds = [int(s) for s in seeds]
    e = _env_fn(env)()
    rows = []
    try:
        for s in seeds:
            rows.append(run_episode(policy, e, seed=s, options=options))
    finally:
        e.close()
    outcomes = [r["outcome"] for r in rows]
    returns = [round(r["return"], 4) for r in rows]
    lengths = [r["steps"] for r in rows]
    res = summarize(outcomes, returns, lengths)
    res.update(
        seeds=seeds,
        outcomes=outcomes,
        returns=returns,
        lengths=lengths,
        starts=[[round(v, 4) for v in r["start"]] for r in rows],
        goals=[[round(v, 4) for v in r["goal"]] for r in rows],
    )
    if options:
        res["options"] = {k: list(v) if isinstance(v, tuple) else v for k, v in options.items()}
    if keep_poses:
        res["poses"] = [r["poses"] for r in rows]
    return res


def goal_seeking_policy(obs: np.ndarray, tolerance: float = 0.15) -> int:
    """Hand-written baseline: turn towards the goal direction, drive straight once aligned.

    Uses only the pose part (entries 0-2), so it is blind to obstacles; with the default actions
    it returns 0 (forward), 1 (forward-left) or 2 (forward-right).

    >>> goal_seeking_policy(np.array([0.0, 1.0, 0.0])), goal_seeking_policy(np.array([1.0, 0, 0]))
    (1, 0)
    """
    goal_angle = math.atan2(float(obs[1]), float(obs[0]))
    error = (goal_angle - float(obs[2]) * math.pi + math.pi) % (2.0 * math.pi) - math.pi
    if abs(error) < tolerance:
        return 0
    return 1 if error > 0 else 2


def held_out_env_config(env_config: Mapping[str, Any]) -> dict[str, Any]:
    """The run's env config with random start/goal on (held-out pairs come from the seeds)."""
    return {**env_config, "random_start_goal": True}


def evaluate_run(
    run_dir: str | os.PathLike,
    n: int = 100,
    policies: Sequence[str] = ("best", "final"),
    save: bool = True,
    device: str | None = "cpu",
) -> dict[str, Any]:
    """Evaluate a run's policies on ``n`` held-out random start/goal pairs and the default pair.

    The held-out seeds are :func:`dqnlib.evaluate.eval_seeds` (disjoint from training seeds),
    the same for every run. Returns (and writes into ``run_dir/eval.json`` if ``save``)
    ``{"env", "n", "seeds", "best": {"held_out", "default"}, "final": {...}}``: one entry per
    policy of ``model.pt`` ('best': highest 20-episode training mean, 'final': the last
    weights), each part holding the :func:`evaluate_rates` fields.
    """
    from .runs import load_json, load_policy, save_json

    run_dir = Path(run_dir)
    env_config = load_json(run_dir / "config.json")["env"]
    cfg = held_out_env_config(env_config)
    res: dict[str, Any] = {"env": cfg, "n": n, "seeds": eval_seeds(n)}
    for which in policies:
        policy = load_policy(run_dir, which, device=device)
        res[which] = {
            "held_out": evaluate_rates(policy, cfg, eval_seeds(n)),
            "default": evaluate_rates(policy, cfg, eval_seeds(1), options={"random": False}),
        }
    if save:
        save_json(run_dir / "eval.json", res)
    return res


def trajectories(
    policy: Any,
    env: Mapping[str, Any] | Callable[[], gym.Env],
    seeds: Iterable[int] = (),
    pairs: Iterable[tuple[Sequence[float], Sequence[float]]] = (),
) -> list[dict[str, Any]]:
    """Greedy episodes (with their poses) from seeds and/or explicit ``(start, goal)`` pairs."""
    e = _env_fn(env)()
    out = []
    try:
        for s in seeds:
            out.append(run_episode(policy, e, seed=int(s)))
        for start, goal in pairs:
            out.append(run_episode(policy, e, seed=0, options={"start": start, "goal": goal}))
    finally:
        e.close()
    return out


def rates_table(
    evals: Mapping[str, Mapping[str, Any]], part: str = "held_out", which: str = "best"
) -> list[dict]:
    """One row per labelled eval dict: n and the rates of ``ev[which][part]``.

    An eval dict without a ``which`` entry (e.g. a baseline) is read as ``ev[part]``.

    >>> ev = {"held_out": summarize(["success", "collision"], [90.0, -100.0], [80, 20])}
    >>> rates_table({"rule": ev})[0]["success"], rates_table({"rule": ev})[0]["collision"]
    (0.5, 0.5)
    """
    rows = []
    for label, ev in evals.items():
        p = ev[which][part] if which in ev else ev[part]
        rows.append(
            {
                "run": label,
                "n": p["n"],
                "success": p["success_rate"],
                "collision": p["collision_rate"],
                "timeout": p["timeout_rate"],
                "mean_return": round(p["mean_return"], 1),
                "mean_steps": round(p["mean_steps"], 1),
            }
        )
    return rows


def markdown_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """A Markdown table of dict rows (keys of the first row are the columns).

    >>> print(markdown_table([{"run": "a", "success": 0.5}]))
    | run | success |
    |---|---|
    | a | 0.5 |
    """
    if not rows:
        return ""
    cols = list(rows[0])
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        lines.append("| " + " | ".join(str(r.get(c, "")) for c in cols) + " |")
    return "\n".join(lines)
