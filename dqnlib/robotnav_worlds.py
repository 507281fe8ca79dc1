"""RobotNav's held-out-worlds test: policies on generated layouts they never saw, and on the
brief's obstacle world.

:func:`evaluate_worlds` runs a run's policy on 50 start/goal pairs of each of the 20 test
layouts (:data:`robotnav_env.TEST_LAYOUTS`, never used for training or validation) and on 500
pairs of the brief's ``"obstacles"`` world, tags every failure with the named hard cases of
:func:`failure_tags`, and writes ``eval_layouts.json`` into the run dir.
:func:`layouts_summary` pools the seeds of each group of runs with 95 % bootstrap intervals
(seeds, then layouts, then pairs: :func:`boot_layouts`), and :func:`layouts_figure` draws the
success per held-out layout and a few trajectories.

    python -m dqnlib.robotnav_worlds      # evaluates the finished runs of GROUPS

>>> cfg = world_config({"name": "robotnav", "scenario": "random", "layouts": "train"}, 7)
>>> cfg["scenario"], cfg["layout_seed"], "layouts" in cfg
('random', 7, False)
>>> boot_layouts(np.ones((3, 4, 5)), n_boot=10).tolist() == [1.0] * 10
True
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .analysis import N_BOOT, estimate, rng_for
from .envs import make_env
from .evaluate import eval_seeds
from .robotnav_eval import evaluate_rates

WORLD_KEYS = ("scenario", "obstacles", "layouts", "layout_seed", "layout_every", "layout_gaps")
"""Env settings that choose the world; :func:`world_config` replaces them."""
NARROW_GAP = 0.6
"""m: a failure is in a *narrow gap* when two walls or obstacles that do not touch each other
are both nearer than this to the robot's centre (the passage is at most ~1.2 m wide)."""
PATH_EVERY = 3
"""Every how many steps a drawn episode path keeps a position (30 cm apart at 1 m/s)."""
FAILURE_TAGS = ("goal_behind_obstacle", "narrow_gap", "dead_end")
"""The named hard cases a failed held-out episode is tagged with (see :func:`failure_tags`)."""


def world_config(env_config: Mapping[str, Any], layout_seed: int | None = None) -> dict:
    """A run's env config moved to another world with random start/goal pairs: the brief's
    ``"obstacles"`` world (``layout_seed`` None) or the generated layout ``layout_seed``."""
    cfg = {k: v for k, v in env_config.items() if k not in WORLD_KEYS}
    cfg["random_start_goal"] = True
    if layout_seed is None:
        return {**cfg, "scenario": "obstacles"}
    return {**cfg, "scenario": "random", "layout_seed": int(layout_seed)}


def _ray(scenario, x: float, y: float, angle: float, reach: float) -> bool:
    """True if the ray from ``(x, y)`` hits a wall or obstacle within ``reach`` metres."""
    from robotnav_env.winnable import point_clearance

    t, c, s = 0.0, math.cos(angle), math.sin(angle)
    while t <= reach:
        clr = point_clearance(scenario, x + t * c, y + t * s)
        if clr < 0.01:
            return True
        t += max(clr, 0.02)
    return False


def failure_tags(scenario, start: Sequence[float], goal: Sequence[float], last) -> list[str]:
    """Named hard cases of a failed episode (its world, start, goal and last pose).

    - ``goal_behind_obstacle``: the robot cannot drive the straight line from start to goal
      (a point of it is nearer than ``ROBOT_RADIUS`` to a wall or obstacle);
    - ``narrow_gap``: it ended between two walls or obstacles that do not touch each other,
      both within :data:`NARROW_GAP` of its centre;
    - ``dead_end``: where it ended, every ray within 60 degrees of the goal direction meets a
      wall or obstacle within 2 m: it was stuck in front of a concave barrier.
    """
    from robotnav_env import ROBOT_RADIUS
    from robotnav_env.layouts import obstacle_gap, wall_gaps
    from robotnav_env.winnable import point_clearance, point_clearance_to

    tags = []
    t = np.linspace(0.0, 1.0, 200)
    xs, ys = start[0] + t * (goal[0] - start[0]), start[1] + t * (goal[1] - start[1])
    line = (point_clearance(scenario, float(a), float(b)) for a, b in zip(xs, ys, strict=True))
    if min(line) < ROBOT_RADIUS:
        tags.append("goal_behind_obstacle")
    x, y = float(last[0]), float(last[1])
    w, h = scenario.width, scenario.height
    near = [o for o in scenario.obstacles if point_clearance_to(o, x, y) < NARROW_GAP]
    walls = [i for i, d in enumerate((x, y, w - x, h - y)) if d < NARROW_GAP]
    apart = any(obstacle_gap(a, b) > 1e-6 for i, a in enumerate(near) for b in near[i + 1 :])
    apart |= any(wall_gaps(o, w, h)[k] > 1e-6 for o in near for k in walls)
    apart |= sorted(walls) in ([0, 2], [1, 3])  # two opposite walls
    if apart:
        tags.append("narrow_gap")
    aim = math.atan2(goal[1] - y, goal[0] - x)
    if all(_ray(scenario, x, y, aim + math.radians(a), 2.0) for a in range(-60, 61, 20)):
        tags.append("dead_end")
    return tags


def boot_layouts(success: np.ndarray, n_boot: int = N_BOOT) -> np.ndarray:
    """Bootstrap distribution of the success rate over ``(seeds, layouts, pairs)`` 0/1 results.

    Three levels: resample the seeds, then the layouts (one resample per draw, shared by the
    seeds, which were all tested on the same layouts), then the pairs of each chosen
    (seed, layout) cell (for 0/1 outcomes a binomial draw, which is exactly that resample).
    The draws follow the data (:func:`dqnlib.analysis.rng_for`).
    """
    success = np.asarray(success, dtype=float)
    n_s, n_l, n_p = success.shape
    rng = rng_for([success.ravel()], "layouts")
    rate = success.mean(axis=2)
    seeds = rng.integers(n_s, size=(n_boot, n_s, 1)) if n_s > 1 else np.zeros((n_boot, 1, 1), int)
    lays = rng.integers(n_l, size=(n_boot, 1, n_l)) if n_l > 1 else np.zeros((n_boot, 1, 1), int)
    cells = rng.binomial(n_p, rate[seeds, lays]) / n_p
    return cells.mean(axis=(1, 2))


def interval(draws: np.ndarray, centre: float) -> dict[str, float]:
    """``{"mean", "ci"}``: the centre and the 95 % percentile interval of bootstrap draws."""
    lo, hi = np.percentile(draws, [2.5, 97.5])
    return {"mean": round(float(centre), 4), "ci": [round(float(lo), 4), round(float(hi), 4)]}


def thin_path(poses: Sequence[Sequence[float]], every: int = PATH_EVERY) -> list[list[float]]:
    """Every ``every``-th position of an episode (and its last), to 1 cm: enough to draw it.

    >>> thin_path([(0.0, 0.0, 1.0), (0.1, 0.0, 1.0), (0.2, 0.0, 1.0)], every=2)
    [[0.0, 0.0], [0.2, 0.0]]
    """
    keep = list(poses[::every]) + ([poses[-1]] if (len(poses) - 1) % every else [])
    return [[round(float(p[0]), 2), round(float(p[1]), 2)] for p in keep]


def _episodes(policy, cfg: dict, seeds: list[int], world: str, keep: int) -> dict[str, Any]:
    """:func:`evaluate_rates` on one world, with the failures tagged and their paths (and
    those of the first ``keep`` episodes) kept to draw (:func:`thin_path`)."""
    res = evaluate_rates(policy, cfg, seeds, keep_poses=True)
    sc = make_env(cfg).unwrapped.scenario
    poses = res.pop("poses")
    del res["seeds"]  # the same pair seeds on every world: the file lists them once
    res["failures"] = [
        {"world": world, "pair": i, "outcome": o, "start": res["starts"][i],
         "goal": res["goals"][i], "steps": res["lengths"][i],
         "tags": failure_tags(sc, res["starts"][i], res["goals"][i], poses[i][-1]),
         "poses": thin_path(poses[i])}
        for i, o in enumerate(res["outcomes"]) if o != "success"
    ]  # fmt: skip
    res["examples"] = [
        {"pair": i, "outcome": res["outcomes"][i], "goal": res["goals"][i],
         "poses": thin_path(poses[i])}
        for i in range(min(keep, len(poses)))
    ]  # fmt: skip
    return res


def evaluate_worlds(
    run_dir: str | os.PathLike,
    which: str = "best",
    layouts: Sequence[int] | None = None,
    pairs: int = 50,
    brief_pairs: int = 500,
    save: bool = True,
    device: str | None = None,
) -> dict[str, Any]:
    """The held-out-worlds test of a run's policy: ``pairs`` start/goal pairs on each test
    layout (default :data:`robotnav_env.TEST_LAYOUTS`, the 20 never trained or validated on)
    and ``brief_pairs`` on the brief's obstacle world, all from the held-out seeds
    (:func:`dqnlib.evaluate.eval_seeds`, the same pairs as ``eval.json``'s test on that world).
    Written to ``run_dir/eval_layouts.json`` if ``save``."""
    from robotnav_env import TEST_LAYOUTS

    from .envs import env_spaces
    from .runs import load_json, load_policy, save_json

    run_dir = Path(run_dir)
    env_config = load_json(run_dir / "config.json")["env"]
    layouts = [int(s) for s in (TEST_LAYOUTS if layouts is None else layouts)]
    obs_shape, n_actions = env_spaces(world_config(env_config))
    policy = load_policy(run_dir, which, device=device, obs_shape=obs_shape, n_actions=n_actions)
    per_layout = {
        str(s): _episodes(policy, world_config(env_config, s), eval_seeds(pairs), f"layout {s}", 1)
        for s in layouts
    }
    brief = _episodes(policy, world_config(env_config), eval_seeds(brief_pairs), "brief", 0)
    oc = [r["outcomes"] for r in per_layout.values()]
    res = {
        "run": run_dir.name, "policy": which, "env": env_config, "test_layouts": layouts,
        "pairs_per_layout": pairs, "seeds": eval_seeds(max(pairs, brief_pairs)),
        "layouts_success_rate": float(np.mean([o == "success" for r in oc for o in r])),
        "brief_success_rate": brief["success_rate"], "layouts": per_layout, "brief": brief,
    }  # fmt: skip
    if save:
        save_json(run_dir / "eval_layouts.json", res)
    return res


def layouts_summary(
    groups: Mapping[str, Sequence[str | os.PathLike]], path: str | os.PathLike | None = None
) -> dict[str, Any]:
    """Per group of runs (label -> run dirs with ``eval_layouts.json``): each seed's success
    on the held-out layouts and the brief's world, the mean over seeds with 95 % bootstrap
    intervals (layouts: :func:`boot_layouts`; brief: seeds then pairs, as
    :func:`dqnlib.analysis.estimate`), the mean per layout, and the failures' outcomes and
    tags (counts, and ``failure_list``: run, world, pair, outcome, tags of each). Written to
    ``path`` as JSON if given."""
    from .runs import load_json, save_json

    out: dict[str, Any] = {"tags": list(FAILURE_TAGS), "narrow_gap_m": NARROW_GAP, "groups": {}}
    for label, dirs in groups.items():
        evs = [load_json(Path(d) / "eval_layouts.json") for d in dirs]
        layouts = evs[0]["test_layouts"]
        succ = np.array([[[o == "success" for o in ev["layouts"][str(s)]["outcomes"]]
                          for s in layouts] for ev in evs], dtype=float)  # fmt: skip
        brief = [[float(o == "success") for o in ev["brief"]["outcomes"]] for ev in evs]
        mean, lo, hi = estimate(brief)
        fails = [{"run": ev["run"], **{k: f[k] for k in ("world", "pair", "outcome", "tags")}}
                 for ev in evs for r in [*ev["layouts"].values(), ev["brief"]]
                 for f in r["failures"]]  # fmt: skip
        out["groups"][label] = {
            "runs": [ev["run"] for ev in evs], "policy": evs[0]["policy"],
            "test_layouts": layouts, "pairs_per_layout": int(succ.shape[2]),
            "brief_pairs": len(brief[0]),
            "layouts": interval(boot_layouts(succ), succ.mean()),
            "brief": {"mean": round(mean, 4), "ci": [round(lo, 4), round(hi, 4)]},
            "per_seed": {"layouts": [round(float(v), 4) for v in succ.mean(axis=(1, 2))],
                         "brief": [round(float(np.mean(b)), 4) for b in brief]},
            "per_layout": dict(zip(map(str, layouts), np.round(succ.mean(axis=(0, 2)), 4).tolist(),
                                   strict=True)),
            "failures": {
                "layouts": int((1 - succ).sum()), "brief": int(sum(len(b) - sum(b) for b in brief)),
                **{k: sum(f["outcome"] == k for f in fails) for k in ("collision", "timeout")},
                **{t: sum(t in f["tags"] for f in fails) for t in FAILURE_TAGS},
                "untagged": sum(not f["tags"] for f in fails),
            },
            "failure_list": fails,
        }  # fmt: skip
    if path is not None:
        save_json(path, out)
    return out


COLOURS = {"success": (30, 150, 60), "collision": (210, 40, 40), "timeout": (230, 140, 20)}
"""Trajectory colours by outcome."""


def _world_panel(ax, ev: dict, layout: int | None, title: str) -> None:
    """One world with the examples' and the failures' trajectories of a run (``ev``)."""
    env = make_env({**world_config(ev["env"], layout), "render_size": 300}).unwrapped
    part = ev["brief"] if layout is None else ev["layouts"][str(layout)]
    img = env.render_background()
    for ep in part["examples"] + part["failures"]:
        img = env.render_trajectory(ep["poses"], frame=img, color=COLOURS[ep["outcome"]],
                                    goal=ep["goal"], show_robot=False)  # fmt: skip
    env.close()
    ax.imshow(img)
    ax.axis("off")
    ax.set_title(title, fontsize=7)


def layouts_figure(
    groups: Mapping[str, Sequence[str | os.PathLike]], path: str | os.PathLike, panels: int = 4
):
    """Success per held-out layout (the mean over seeds, each seed a dot; the brief's world
    last) for each group of runs, then one row per group: its first run's trajectories on the
    ``panels`` layouts with the lowest mean success over all groups (green: success, red:
    collision, orange: timeout; the first two pairs and every failure). Returns the figure
    (saved to ``path``)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from .runs import load_json

    evs = {
        g: [load_json(Path(d) / "eval_layouts.json") for d in dirs] for g, dirs in groups.items()
    }
    layouts = next(iter(evs.values()))[0]["test_layouts"]
    rate = {g: np.array([[r["layouts"][str(s)]["success_rate"] for s in layouts] + [
        r["brief"]["success_rate"]] for r in runs]) for g, runs in evs.items()}  # fmt: skip
    fig = plt.figure(figsize=(2.6 * panels, 2.4 + 2.7 * len(evs)))
    grid = fig.add_gridspec(1 + len(evs), panels, height_ratios=[1.0] + [1.2] * len(evs))
    ax = fig.add_subplot(grid[0, :])
    x = np.arange(len(layouts) + 1)
    for k, (g, r) in enumerate(rate.items()):
        dx = (k - (len(rate) - 1) / 2) * 0.25
        ax.scatter(np.repeat(x + dx, r.shape[0]), r.T.ravel(), s=6, alpha=0.4, color=f"C{k}")
        ax.plot(x + dx, r.mean(axis=0), "o", color=f"C{k}", label=g, ms=5)
    ax.axhline(0.97, color="grey", lw=0.8, ls="--")
    ax.set_xticks(x, [str(s - layouts[0]) for s in layouts] + ["brief"], fontsize=7)
    ax.set_xlabel(f"held-out test layout (seed - {layouts[0]}) and the brief's world", fontsize=8)
    ax.set_ylabel("success rate", fontsize=8)
    ax.legend(fontsize=7, loc="lower left")
    mean = np.mean([r.mean(axis=0)[:-1] for r in rate.values()], axis=0)
    hard = [layouts[i] for i in np.argsort(mean, kind="stable")[:panels]]
    for row, (g, runs) in enumerate(evs.items(), start=1):
        for col, s in enumerate(hard):
            sr = runs[0]["layouts"][str(s)]["success_rate"]
            _world_panel(fig.add_subplot(grid[row, col]), runs[0], s,
                         f"{g}: {runs[0]['run'][-2:]}, layout {s}\nsuccess {sr:.0%}")  # fmt: skip
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return fig


GROUPS = {
    "brief's world, 150k": "results/robotnav/part2/double_dueling-obstacles_map-s{}",
    "generated layouts, 150k": "results/robotnav/part2_random/double_dueling-random_map-s{}",
    "brief's world, 400k": "results/robotnav/part2_long/double_dueling-obstacles_map-s{}",
    "generated layouts, 400k": "results/robotnav/part2_random_long/double_dueling-random_map-s{}",
    "narrow-gap layouts, 400k": (
        "results/robotnav/part2_random_narrow/double_dueling-random_map-s{}"
    ),
}
"""The runs compared by :func:`main` (seeds 0-2 each): trained on the brief's world only
(experiments/part2.toml, part2_long.toml) or on generated layouts (part2_random.toml,
part2_random_long.toml, part2_random_narrow.toml); the test layouts are the default
("wide") style for every group."""


def main(argv: Sequence[str] | None = None) -> None:
    """Evaluate every finished run of :data:`GROUPS` that has no ``eval_layouts.json`` yet,
    then write ``results/robotnav/layouts_summary.json`` and ``report/figures/rn_layouts.png``
    for the groups whose three seeds are all evaluated."""
    import argparse

    from .runs import load_json

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--redo", action="store_true", help="evaluate again even if evaluated")
    args = ap.parse_args(argv)
    done: dict[str, list[Path]] = {}
    for label, pattern in GROUPS.items():
        dirs = [Path(pattern.format(s)) for s in (0, 1, 2)]
        for d in dirs:
            finished = (d / "config.json").exists() and load_json(d / "config.json").get(
                "completed")  # fmt: skip
            if finished and (args.redo or not (d / "eval_layouts.json").exists()):
                print(f"{d}: held-out worlds", flush=True)
                evaluate_worlds(d)
        if all((d / "eval_layouts.json").exists() for d in dirs):
            done[label] = dirs
    if done:
        out = layouts_summary(done, "results/robotnav/layouts_summary.json")
        for label, g in out["groups"].items():
            print(f"{label}: layouts {g['layouts']}, brief {g['brief']}")
        layouts_figure(done, "report/figures/rn_layouts.png")


if __name__ == "__main__":
    main()
