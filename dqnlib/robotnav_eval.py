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

from .analysis import wilson
from .envs import make_env
from .evaluate import eval_seeds
from .naming import seed_group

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
    """Rates of each outcome (with Wilson 95 % intervals), mean/std return and mean steps.

    >>> s = summarize(["success", "timeout"], [90.0, -30.0], [100, 500])
    >>> s["success_rate"], s["timeout_rate"], s["mean_return"], s["mean_steps"]
    (0.5, 0.5, 30.0, 300.0)
    >>> s["success_ci"]
    [0.0945, 0.9055]
    """
    n = len(outcomes)
    out: dict[str, Any] = {"n": n}
    for kind in OUTCOMES:
        k = sum(o == kind for o in outcomes)
        out[f"{kind}_rate"] = k / n if n else float("nan")
        out[f"{kind}_ci"] = [round(v, 4) for v in wilson(k, n)]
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


def rotate_goal_seeking_policy(obs: np.ndarray, turn_above: float = 0.6) -> int:
    """Hand-written baseline for ``actions="rotate"``: turn on the spot (3 left, 4 right) while
    more than ``turn_above`` rad off the goal direction, else :func:`goal_seeking_policy`.

    >>> rotate_goal_seeking_policy(np.array([0.0, 1.0, 0.0])), rotate_goal_seeking_policy(
    ...     np.array([1.0, 0.1, 0.0]))
    (3, 0)
    """
    goal_angle = math.atan2(float(obs[1]), float(obs[0]))
    error = (goal_angle - float(obs[2]) * math.pi + math.pi) % (2.0 * math.pi) - math.pi
    if abs(error) > turn_above:
        return 3 if error > 0 else 4
    return goal_seeking_policy(obs)


def held_out_env_config(
    env_config: Mapping[str, Any], layouts: str = "validation"
) -> dict[str, Any]:
    """The run's env config with random start/goal on (held-out pairs come from the seeds).

    A run on generated worlds (``scenario="random"`` without a fixed ``layout_seed``) is
    held out on other worlds too: ``layouts`` (``"validation"``, what the campaign validates
    on, or ``"test"``), a new one drawn at every seeded reset (``layout_every=1``), so each
    seed gives the same episode whatever ran before it.
    """
    out = {**env_config, "random_start_goal": True}
    if out.get("scenario") == "random" and out.get("layout_seed") is None:
        out.update(layouts=layouts, layout_every=1)
    return out


def evaluate_run(
    run_dir: str | os.PathLike,
    n: int = 100,
    policies: Sequence[str] = ("best", "final"),
    save: bool = True,
    device: str | None = None,
    hard_cases: bool = True,
) -> dict[str, Any]:
    """Evaluate a run's policies on ``n`` held-out random start/goal pairs and the default pair.

    The held-out seeds are :func:`dqnlib.evaluate.eval_seeds` (disjoint from training seeds),
    the same for every run. Returns (and writes into ``run_dir/eval.json`` if ``save``)
    ``{"env", "n", "seeds", "best": {"held_out", "default", "hard_cases"}, "final": {...}}``:
    one entry per policy of ``model.pt`` ('best': the best validated policy where the run
    validated, else the highest 20-episode training mean; 'final': the last weights), each
    part holding the :func:`evaluate_rates` fields (``hard_cases``: :func:`hard_case_results`,
    with ``names`` and ``poses``, if ``hard_cases``). ``device``: where the policies run
    (None: CUDA when present, as :func:`dqnlib.runs.load_policy` picks).
    """
    from .runs import load_json, load_policy, save_json

    if not (isinstance(n, int) and not isinstance(n, bool) and n >= 1):
        raise ValueError(f"n={n!r} must be an integer >= 1 (held-out start/goal pairs)")
    if isinstance(policies, str) or not policies:
        raise ValueError(f"policies={policies!r} must be a non-empty list, e.g. ['best', 'final']")
    run_dir = Path(run_dir)
    env_config = load_json(run_dir / "config.json")["env"]
    cfg = held_out_env_config(env_config, layouts="test")
    res: dict[str, Any] = {"env": cfg, "n": n, "seeds": eval_seeds(n)}
    from .envs import env_spaces

    obs_shape, n_actions = env_spaces(cfg)  # a model.pt for another env: a clear error
    for which in policies:
        policy = load_policy(run_dir, which, device=device, obs_shape=obs_shape,
                             n_actions=n_actions)  # fmt: skip
        res[which] = {
            "held_out": evaluate_rates(policy, cfg, eval_seeds(n)),
            "default": evaluate_rates(policy, cfg, eval_seeds(1), options={"random": False}),
        }
        if hard_cases and str(env_config.get("scenario", "empty")) in HARD_CASES:
            res[which]["hard_cases"] = hard_case_results(policy, env_config)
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


def config_name(run_name: str) -> str:
    """A run's configuration: its name without the seed suffix.

    >>> config_name("map_size=15-double_dueling-obstacles_map-s1")
    'map_size=15-double_dueling-obstacles_map'
    """
    return seed_group(run_name)[0]


def config_rates(
    run_dirs: Iterable[str | os.PathLike], which: str = "best", part: str = "held_out"
) -> list[dict[str, Any]]:
    """One row per configuration (runs whose names differ only in the seed): each seed's
    success rate, then the outcomes pooled over the seeds with Wilson 95 % intervals.

    Only runs trained to their budget (``completed`` in config.json) with an ``eval.json``
    count; ``left_out`` names the others (unfinished, or not evaluated yet), so a table never
    shows a partial run as a finished one. Rows come in the order of ``run_dirs``.
    """
    from .runs import load_json

    rows: dict[str, dict[str, Any]] = {}
    for d in map(Path, run_dirs):
        row = rows.setdefault(config_name(d.name), {
            "config": config_name(d.name), "runs": [], "seeds": [], "per_seed": [],
            "counts": dict.fromkeys(OUTCOMES, 0), "n": 0, "left_out": [],
        })  # fmt: skip
        meta = load_json(d / "config.json") if (d / "config.json").exists() else {}
        ev = load_json(d / "eval.json") if (d / "eval.json").exists() else None
        if not (meta.get("completed") and ev and which in ev and part in ev[which]):
            row["left_out"].append(d.name)
            continue
        oc = ev[which][part]["outcomes"]
        row["runs"].append(d.name)
        row["seeds"].append(meta.get("seed"))
        row["per_seed"].append(oc.count("success") / len(oc))
        row["n"] += len(oc)
        for kind in OUTCOMES:
            row["counts"][kind] += oc.count(kind)
    out = []
    for row in rows.values():
        n = row["n"]
        for kind in OUTCOMES:
            k = row["counts"][kind]
            row[kind] = k / n if n else float("nan")
            row[f"{kind}_ci"] = list(wilson(k, n)) if n else [float("nan")] * 2
        out.append(row)
    return out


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


# ----------------------------------------------------------------------------- hard cases
HARD_CASES: dict[str, list[dict[str, Any]]] = {
    "empty": [
        {"name": "goal_behind", "start": (3.0, 5.0, 0.0), "goal": (0.8, 5.0)},
        {"name": "start_in_corner", "start": (0.5, 0.5, -3 * math.pi / 4), "goal": (6.0, 6.0)},
        {"name": "goal_across_map", "start": (0.5, 9.5, math.pi / 2), "goal": (9.5, 0.5)},
        {"name": "start_facing_wall", "start": (0.45, 5.0, math.pi), "goal": (9.0, 5.0)},
    ],
    "obstacles": [
        {"name": "goal_behind_obstacle", "start": (3.0, 5.0, 0.0), "goal": (7.0, 5.0)},
        {"name": "goal_behind_wall", "start": (2.5, 8.5, -math.pi / 2), "goal": (2.5, 5.8)},
        {"name": "start_in_corner", "start": (0.5, 0.5, -3 * math.pi / 4), "goal": (8.5, 8.5)},
        {"name": "goal_across_map", "start": (0.5, 9.5, math.pi / 2), "goal": (9.5, 0.5)},
        {"name": "start_facing_wall", "start": (0.45, 5.0, math.pi), "goal": (9.0, 5.0)},
        {"name": "start_facing_obstacle", "start": (3.55, 5.0, 0.0), "goal": (8.5, 6.0)},
    ],
}
"""Named start/goal pairs per scenario: the brief's "different goal and starting positions".

``goal_behind_obstacle`` puts the 2 m central box between start and goal, ``goal_behind_wall``
the 3 m bar at y = 7; ``start_in_corner`` faces the corner with 0.25 m between the robot and
both walls, ``start_facing_wall`` / ``start_facing_obstacle`` face a wall or the box 0.2 m
away; ``goal_across_map`` is the longest diagonal, starting off the goal direction.
"""


def hard_case_results(policy: Any, env_config: Mapping[str, Any]) -> dict[str, Any]:
    """One greedy episode per named hard case of the env's scenario.

    Returns the :func:`evaluate_rates` fields (one entry per case, in order) plus ``names``,
    ``winnable`` (the env's own check for each pair with these actions; a pair it rejects is
    still run, with ``allow_unwinnable``) and ``poses`` (to draw).
    """
    from robotnav_env.winnable import winnable

    cfg = {k: v for k, v in env_config.items() if k != "random_start_goal"}
    cases = HARD_CASES[str(cfg.get("scenario", "empty"))]
    e = _env_fn(cfg)()
    u = e.unwrapped
    rows, ok = [], []
    try:
        for case in cases:
            won = winnable(u.scenario, case["start"], case["goal"], u.actions, u.goal_radius)[0]
            ok.append(bool(won))
            opts = {"start": case["start"], "goal": case["goal"], "allow_unwinnable": True}
            rows.append(run_episode(policy, e, seed=0, options=opts))
    finally:
        e.close()
    outcomes = [r["outcome"] for r in rows]
    returns = [round(r["return"], 4) for r in rows]
    lengths = [r["steps"] for r in rows]
    res = summarize(outcomes, returns, lengths)
    res.update(
        names=[c["name"] for c in cases],
        winnable=ok,
        outcomes=outcomes,
        returns=returns,
        lengths=lengths,
        starts=[[round(v, 4) for v in r["start"]] for r in rows],
        goals=[[round(v, 4) for v in r["goal"]] for r in rows],
        poses=[[[round(v, 3) for v in p] for p in r["poses"]] for r in rows],
    )
    return res


# ----------------------------------------------------------------------------- search
def search_path(
    env: gym.Env,
    start: Sequence[float],
    goal: Sequence[float],
    repeat: int = 3,
    max_expansions: int = 4000,
    weight: float = 2.0,
) -> list[int] | None:
    """Find an action sequence that drives the real env from ``start`` into the goal.

    Independent of the env's own winnability check: a weighted A* over the env's actions,
    each held for ``repeat`` steps, stepping the pymunk physics itself (the robot is placed
    with :meth:`robotnav_env.RobotNavEnv.teleport`). Poses are merged on a
    0.15 m x 0.15 m x 22.5 deg lattice. Returns the per-step actions (the last step enters the
    goal disc), or None when no sequence is found within ``max_expansions`` expansions.
    """
    import heapq

    u = env.unwrapped
    goal = (float(goal[0]), float(goal[1]))
    n_act = int(u.action_space.n)
    speed = max(abs(v) for v, _ in u.actions) or 1.0
    step_len = speed * 0.1

    def key(p):
        return (round(p[0] / 0.15), round(p[1] / 0.15), round(p[2] / (math.pi / 8)) % 16)

    def h(p):
        return max(math.hypot(goal[0] - p[0], goal[1] - p[1]) - u.goal_radius, 0.0) / step_len

    start = tuple(float(v) for v in start)
    heap = [(weight * h(start), 0, 0, start, ())]
    seen = {key(start)}
    counter = 0
    expansions = 0
    while heap and expansions < max_expansions:
        _, g, _, pose, path = heapq.heappop(heap)
        expansions += 1
        for a in range(n_act):
            u.teleport(pose, goal)
            info: dict[str, Any] = {}
            done = False
            taken = 0
            for _ in range(repeat):
                _, _, terminated, _, info = u.step(a)
                taken += 1
                if terminated:
                    done = True
                    break
            new_path = path + (a,) * taken
            if done:
                if info["is_success"]:
                    return list(new_path)
                continue
            p = tuple(info["pose"])
            k = key(p)
            if k in seen:
                continue
            seen.add(k)
            counter += 1
            heapq.heappush(heap, (g + taken + weight * h(p), g + taken, counter, p, new_path))
    return None


def survives_exhaustive(env: gym.Env, start: Sequence[float], depth: int = 10) -> bool:
    """True if some sequence of ``depth`` actions from ``start`` avoids every collision.

    Depth-first over all ``n_actions ** depth`` sequences (pruned at the first collision),
    stepping the real env; independent of the env's own check.
    """
    u = env.unwrapped
    w, h = u.world_size
    corners = [(0.5, 0.5), (w - 0.5, 0.5), (0.5, h - 0.5), (w - 0.5, h - 0.5)]
    far = max(corners, key=lambda c: math.hypot(c[0] - start[0], c[1] - start[1]))
    n_act = int(u.action_space.n)

    def dfs(pose, d) -> bool:
        if d == 0:
            return True
        for a in range(n_act):
            u.teleport(pose, far)
            _, _, terminated, _, info = u.step(a)
            if not (terminated and info["collision"]) and dfs(tuple(info["pose"]), d - 1):
                return True
        return False

    return dfs(tuple(float(v) for v in start), depth)


def hard_case_figure(
    run_dirs: Mapping[str, str | os.PathLike], path: str | os.PathLike, which: str = "best"
):
    """One row of hard-case trajectory panels per run, read from each run's ``eval.json``.

    ``run_dirs`` maps a label to a run directory evaluated by :func:`evaluate_run` (with hard
    cases). Returns the figure (saved to ``path``).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from .runs import load_json

    labelled = []
    for label, d in run_dirs.items():
        ev = load_json(Path(d) / "eval.json")
        labelled.append((label, ev["env"], ev[which]["hard_cases"]))
    cols = max(len(hc["names"]) for _, _, hc in labelled)
    fig, axes = plt.subplots(
        len(labelled), cols, figsize=(2.4 * cols, 2.75 * len(labelled)), squeeze=False
    )
    colours = {"success": (30, 150, 60), "collision": (210, 40, 40), "timeout": (230, 140, 20)}
    for row, (label, env_cfg, hc) in enumerate(labelled):
        cfg = {k: v for k, v in env_cfg.items() if k != "random_start_goal"}
        e = _env_fn({**cfg, "render_size": 300})()
        try:
            for k in range(cols):
                ax = axes[row, k]
                ax.axis("off")
                if k >= len(hc["names"]):
                    continue
                img = e.unwrapped.render_trajectory(
                    hc["poses"][k], color=colours[hc["outcomes"][k]], goal=hc["goals"][k]
                )
                ax.imshow(img)
                ax.set_title(
                    f"{label}\n{hc['names'][k].replace('_', ' ')}: {hc['outcomes'][k]} "
                    f"({hc['lengths'][k]})",
                    fontsize=7,
                )
        finally:
            e.close()
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return fig
