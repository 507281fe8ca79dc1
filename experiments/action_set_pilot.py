"""A learning-free pilot that compares CarRacing action sets with a scripted driver (issue 12).

A pure-pursuit lane follower reads privileged state from the unwrapped env (the car's pose and
speed, the track's centre line), computes a desired ``[steer, gas, brake]`` and plays the
*nearest* action of a candidate set (a squared distance in ``[steer, gas, brake]`` with a tuned
weight on steering; weight 1 is Euclidean), at the campaign's action repeat of 4. Candidates:
``discrete`` (the env's own 5 actions as the env applies them: steer 0.6, gas 0.2, brake 0.8)
and ``basic5``, ``smooth7``, ``grid9`` (:data:`dqnlib.carracing.ACTION_SETS` through the
continuous env). A reference row plays the exact desired command through the continuous env (a
one-action set rewritten each decision): what the controller does without a discrete set, for
scale; it is not a candidate.

The controller's parameters are tuned once, by one small grid search on a few tuning tracks
(seeds ``TUNING_SEED_BASE + j``), and then run unchanged on the pilot tracks (seeds
``PILOT_SEED_BASE + i``), which are disjoint from the project's training seeds (small ints), test
seeds (1e9+) and validation seeds (2e9+), and from the tuning tracks. The primary result uses one
parameter set for every candidate (the grid point with the best mean over the candidates); as a
sensitivity check each set also runs with its own best grid point from the same search. The
score is the env's own return: the same env as the campaign's (``make_carracing``: frame stack 4,
action repeat 4, no early stop, 1000 frames, fast renderer, static colours); the pixels are
rendered but the controller does not read them.

    python experiments/action_set_pilot.py [--tracks N] [--out PATH]

writes ``results/carracing/action_set_pilot.json``: settings, per-set per-track rows, a per-set
summary (mean return with a 95 % bootstrap CI over tracks, laps completed, mean frames to finish)
and a one-line conclusion computed from those numbers.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import platform
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # runnable as a script from anywhere
    sys.path.insert(0, str(ROOT))

from dqnlib.analysis import bootstrap_ci  # noqa: E402
from dqnlib.carracing import ACTION_SETS, make_carracing  # noqa: E402
from dqnlib.evaluate import EVAL_SEED_BASE, VALIDATION_SEED_BASE  # noqa: E402

PILOT_SEED_BASE = 3 * 10**9
"""Pilot track ``i`` uses seed ``PILOT_SEED_BASE + i``: above the validation (2e9+) and test
(1e9+) seeds and far above the training seeds."""
TUNING_SEED_BASE = PILOT_SEED_BASE + 1_000_000
"""Tuning track ``j`` uses seed ``TUNING_SEED_BASE + j``: disjoint from the pilot tracks."""

DISCRETE_ENV_ACTIONS: list[list[float]] = [
    [0.0, 0.0, 0.0],  # 0 nothing
    [0.6, 0.0, 0.0],  # 1 right
    [-0.6, 0.0, 0.0],  # 2 left
    [0.0, 0.2, 0.0],  # 3 gas
    [0.0, 0.0, 0.8],  # 4 brake
]
"""The discrete env's 5 actions as ``[steer, gas, brake]`` in the continuous env's convention
(CarRacing applies ``steer(-0.6 * (a == 1) + 0.6 * (a == 2))``, ``gas(0.2 * (a == 3))``,
``brake(0.8 * (a == 4))`` and ``steer(-action[0])`` in continuous mode)."""

CANDIDATES = ("discrete", "basic5", "smooth7", "grid9")
REFERENCE = "exact_continuous"
"""The reference: the exact desired command through the continuous env (not a candidate)."""

ENV_SETTINGS: dict[str, Any] = {
    "frame_stack": 4,
    "action_repeat": 4,
    "early_stop_patience": None,
    "max_episode_steps": 1000,
    "fast": True,
    "render_skip": True,
    "randomize": False,
    "lap_complete_percent": 0.95,
}
"""The campaign's evaluation env (experiments/part1_matrix.toml without the training early stop)."""

BRAKE_MAX = 0.8
"""The controller never asks for more brake: at 0.9+ CarRacing locks the wheels."""


@dataclass(frozen=True)
class Params:
    """The controller's parameters (distances in Box2D units, speeds in units/s, angles in rad).

    Steering: aim at the centre-line point ``lookahead + lookahead_per_speed * speed`` ahead of
    the nearest waypoint; steer = clip(steer_gain * heading error to it). Speed: the target is
    ``v_max`` on straights, falling linearly to ``v_min`` as the largest track heading change
    within ``preview + preview_per_speed * speed`` ahead grows to ``turn_ref``; gas =
    clip(gas_gain * (target - speed)) * clip(1 - steer_gas_cut * |steer|) (full gas with a hard
    steer spins the car), brake = clip(brake_gain * (speed - target - brake_margin)). Mapping:
    the set's action nearest to the desired command under the squared distance
    ``steer_weight * dsteer**2 + dgas**2 + dbrake**2`` (``steer_weight`` 1: Euclidean).
    """

    lookahead: float = 10.0
    lookahead_per_speed: float = 0.3
    steer_gain: float = 1.0
    v_max: float = 90.0
    v_min: float = 35.0
    preview: float = 15.0
    preview_per_speed: float = 0.5
    turn_ref: float = 1.2
    gas_gain: float = 0.1
    brake_gain: float = 0.1
    brake_margin: float = 5.0
    steer_gas_cut: float = 1.0
    steer_weight: float = 1.0


TUNING_GRID: dict[str, tuple[float, ...]] = {
    "steer_gain": (1.0, 1.5, 2.5),
    "v_max": (70.0, 100.0),
    "steer_weight": (1.0, 4.0),
}
"""The grid searched once on the tuning tracks; the other parameters keep their defaults."""


def action_table(name: str) -> np.ndarray:
    """A candidate's actions as rows of ``[steer, gas, brake]`` (as the env applies them)."""
    if name == "discrete":
        return np.asarray(DISCRETE_ENV_ACTIONS, dtype=np.float64)
    if name in ACTION_SETS:
        return np.asarray(ACTION_SETS[name], dtype=np.float64)
    raise ValueError(f"unknown action set {name!r}; valid: {list(CANDIDATES)}")


def nearest_action(command: Any, table: np.ndarray, steer_weight: float = 1.0) -> int:
    """Index of the row of ``table`` nearest to ``command``: squared distance
    ``steer_weight * dsteer**2 + dgas**2 + dbrake**2`` (1: Euclidean); the first on ties."""
    diff = np.asarray(table, dtype=np.float64) - np.asarray(command, dtype=np.float64)
    d = steer_weight * diff[:, 0] ** 2 + diff[:, 1] ** 2 + diff[:, 2] ** 2
    return int(np.argmin(d))


def heading_error(x: float, y: float, angle: float, tx: float, ty: float) -> float:
    """Angle (rad) from the car's heading to the point ``(tx, ty)``, positive to the right.

    The hull's forward axis is its local +y, i.e. ``(-sin angle, cos angle)`` in the world; its
    right is local +x, ``(cos angle, sin angle)``. Positive = steer right (action ``steer > 0``).
    """
    dx, dy = tx - x, ty - y
    forward = -math.sin(angle) * dx + math.cos(angle) * dy
    right = math.cos(angle) * dx + math.sin(angle) * dy
    return math.atan2(right, forward)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


class Controller:
    """Pure pursuit along the centre line of one track, with a curve-aware target speed."""

    def __init__(self, track: list, params: Params):
        self.p = params
        self.xy = np.asarray([(t[2], t[3]) for t in track], dtype=np.float64)
        seg = np.roll(self.xy, -1, axis=0) - self.xy
        self.heading = np.arctan2(seg[:, 1], seg[:, 0])  # direction of travel at each waypoint
        self.spacing = float(np.mean(np.hypot(seg[:, 0], seg[:, 1])))
        self.n = len(self.xy)
        self.idx = 0  # the car starts on waypoint 0

    def nearest_index(self, x: float, y: float) -> int:
        """The nearest waypoint, searched near the last one (global search if the car is lost)."""
        window = (self.idx + np.arange(-10, 41)) % self.n
        d = np.hypot(self.xy[window, 0] - x, self.xy[window, 1] - y)
        if d.min() > 20.0:  # off the road and far from the last known place
            d_all = np.hypot(self.xy[:, 0] - x, self.xy[:, 1] - y)
            self.idx = int(np.argmin(d_all))
        else:
            self.idx = int(window[int(np.argmin(d))])
        return self.idx

    def command(self, x: float, y: float, angle: float, speed: float) -> np.ndarray:
        """Desired ``[steer, gas, brake]`` for the car at ``(x, y)``, ``angle``, ``speed``."""
        p = self.p
        i = self.nearest_index(x, y)
        ahead = max(1, round((p.lookahead + p.lookahead_per_speed * speed) / self.spacing))
        tx, ty = self.xy[(i + ahead) % self.n]
        steer = float(np.clip(p.steer_gain * heading_error(x, y, angle, tx, ty), -1.0, 1.0))
        k = max(1, round((p.preview + p.preview_per_speed * speed) / self.spacing))
        window = (i + np.arange(k + 1)) % self.n
        turn = float(np.max(np.abs(_wrap(self.heading[window] - self.heading[i]))))
        target = p.v_max - (p.v_max - p.v_min) * min(1.0, turn / p.turn_ref)
        gas = float(np.clip(p.gas_gain * (target - speed), 0.0, 1.0))
        gas *= float(np.clip(1.0 - p.steer_gas_cut * abs(steer), 0.0, 1.0))
        brake = float(np.clip(p.brake_gain * (speed - target - p.brake_margin), 0.0, BRAKE_MAX))
        return np.array([steer, gas, brake])


def crossed_start(
    prev_idx: int, idx: int, n: int, visited: float, percent: float, margin: int = 15
) -> bool:
    """Whether the car's nearest waypoint went from the last ``margin`` of the ``n`` to the first
    ``margin`` (it drove forwards over the start line) with more than ``percent`` of the tiles
    visited: a lap by the rule ``lap_complete_percent`` describes.

    Gymnasium 1.4's CarRacing checks that rule only on a tile's first visit, and tile 0 is
    visited at the start, so in practice it ends a lap only when every tile has been visited
    (Gymnasium issue #1269); this tells the two apart.
    """
    return prev_idx >= n - margin and idx < margin and visited > percent


def make_env(set_name: str):
    """The campaign's env for a candidate set (or the reference); returns ``(env, table)``.

    For the reference, ``table`` is the env's one-row action table, rewritten each decision.
    """
    if set_name == "discrete":
        return make_carracing(continuous=False, **ENV_SETTINGS), action_table("discrete")
    name = "basic5" if set_name == REFERENCE else set_name
    env = make_carracing(continuous=True, action_set=name, **ENV_SETTINGS)
    if set_name != REFERENCE:
        return env, action_table(set_name)
    inner = env
    while not hasattr(inner, "table"):  # the DiscreteActionSet wrapper
        inner = inner.env
    inner.table = np.zeros((1, 3), dtype=inner.table.dtype)
    return env, inner


def run_episode(
    set_name: str, seed: int, params: Params, max_decisions: int | None = None, env_table=None
) -> dict[str, Any]:
    """One episode of the controller on track ``seed`` through ``set_name``'s actions."""
    env, table = env_table if env_table is not None else make_env(set_name)
    try:
        env.reset(seed=int(seed))
        base = env.unwrapped
        ctl = Controller(base.track, params)
        total, frames, decisions, lap, done = 0.0, 0, 0, False, False
        lap95_frames = None
        counts = np.zeros(1 if set_name == REFERENCE else len(table), dtype=int)
        while not done and (max_decisions is None or decisions < max_decisions):
            hull = base.car.hull
            x, y = hull.position
            speed = float(np.hypot(*hull.linearVelocity))
            prev_idx = ctl.idx
            cmd = ctl.command(float(x), float(y), float(hull.angle), speed)
            visited = base.tile_visited_count / ctl.n
            if lap95_frames is None and crossed_start(
                prev_idx, ctl.idx, ctl.n, visited, base.lap_complete_percent
            ):
                lap95_frames = frames
            if set_name == REFERENCE:
                table.table[0] = cmd
                action = 0
            else:
                action = nearest_action(cmd, table, params.steer_weight)
            counts[action] += 1
            _, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            frames += int(info["frames"])
            decisions += 1
            done = terminated or truncated
            lap = lap or bool(info.get("lap_finished", False))
        if lap and lap95_frames is None:  # every tile visited before reaching the start line
            lap95_frames = frames
        tiles = int(base.tile_visited_count)
        n_tiles = len(base.track)
    finally:
        if env_table is None:
            env.close()
    return {
        "set": set_name,
        "seed": int(seed),
        "return": round(total, 3),
        "tiles_visited": tiles,
        "track_tiles": n_tiles,
        "tiles_fraction": round(tiles / n_tiles, 4),
        "frames": frames,
        "decisions": decisions,
        "lap_completed": lap,
        "lap_95": lap95_frames is not None,
        "lap_95_frames": lap95_frames,
        "action_counts": counts.tolist(),
    }


class Pilot:
    """Runs episodes, keeping one env per set open and caching results: an episode is a
    deterministic function of (set, seed, parameters), so a repeated one is not run again."""

    def __init__(self, max_decisions: int | None = None):
        self.max_decisions = max_decisions
        self.envs: dict[str, tuple] = {}
        self.cache: dict[tuple, dict[str, Any]] = {}

    def episode(self, set_name: str, seed: int, params: Params) -> dict[str, Any]:
        if set_name == REFERENCE:  # no action set: the mapping's weight does not matter
            params = replace(params, steer_weight=1.0)
        key = (set_name, int(seed), params)
        if key not in self.cache:
            if set_name not in self.envs:
                self.envs[set_name] = make_env(set_name)
            self.cache[key] = run_episode(
                set_name, seed, params, self.max_decisions, self.envs[set_name]
            )
        return dict(self.cache[key])

    def close(self) -> None:
        for env, _ in self.envs.values():
            env.close()
        self.envs.clear()


def tune(
    pilot: Pilot,
    seeds: list[int],
    grid: dict[str, tuple[float, ...]],
    candidates: tuple[str, ...] = CANDIDATES,
):
    """One grid search on the tuning tracks, every set (and the reference) at every grid point.

    Returns ``(shared, per_set, trials)``: ``shared`` the parameters with the best mean over the
    candidate sets' mean returns (one controller for all); ``per_set`` each set's own best; the
    first grid point wins ties.
    """
    names = list(grid)
    trials = []
    for values in itertools.product(*(grid[k] for k in names)):
        point = dict(zip(names, values, strict=True))
        params = replace(Params(), **point)
        per_set = {}
        for name in (*candidates, REFERENCE):
            rets = [pilot.episode(name, s, params)["return"] for s in seeds]
            per_set[name] = {"returns": rets, "mean": round(float(np.mean(rets)), 3)}
        cand = round(float(np.mean([per_set[c]["mean"] for c in candidates])), 3)
        trials.append({"params": point, "per_set": per_set, "candidate_mean": cand})
        print(f"tuning {point}: candidates {cand:.1f}", flush=True)
    best = max(trials, key=lambda t: t["candidate_mean"])
    shared = replace(Params(), **best["params"])
    per_set = {
        name: replace(Params(), **max(trials, key=lambda t: t["per_set"][name]["mean"])["params"])
        for name in (*candidates, REFERENCE)
    }
    return shared, per_set, trials


def summarize(
    rows: list[dict[str, Any]], reps: int = 10_000, candidates: tuple[str, ...] = CANDIDATES
) -> dict[str, Any]:
    """Per set: mean return and its 95 % bootstrap CI over tracks, laps (the env's, and by the
    95 % rule), mean frames to finish them, and the paired per-track difference of the best
    candidate's return minus this set's, with its 95 % bootstrap CI."""
    out: dict[str, Any] = {}
    by_set: dict[str, dict[int, float]] = {}
    for name in dict.fromkeys(r["set"] for r in rows):
        mine = [r for r in rows if r["set"] == name]
        rets = [r["return"] for r in mine]
        by_set[name] = {r["seed"]: r["return"] for r in mine}
        lo, hi = bootstrap_ci([rets], reps=reps, seed=0)
        done = [r["frames"] for r in mine if r["lap_completed"]]
        done95 = [r["lap_95_frames"] for r in mine if r["lap_95"]]
        out[name] = {
            "tracks": len(mine),
            "mean_return": round(float(np.mean(rets)), 2),
            "ci95": [round(lo, 2), round(hi, 2)],
            "std_return": round(float(np.std(rets)), 2),
            "min_return": round(float(np.min(rets)), 2),
            "mean_tiles_fraction": round(float(np.mean([r["tiles_fraction"] for r in mine])), 4),
            "laps_completed": len(done),
            "laps_completed_text": f"{len(done)}/{len(mine)}",
            "mean_frames_to_finish": round(float(np.mean(done)), 1) if done else None,
            "laps_95": len(done95),
            "laps_95_text": f"{len(done95)}/{len(mine)}",
            "mean_frames_to_lap_95": round(float(np.mean(done95)), 1) if done95 else None,
        }
    cands = [c for c in candidates if c in out]
    if cands:
        best = max(cands, key=lambda c: out[c]["mean_return"])  # the first on ties
        for name, s in out.items():
            if name == best:
                continue
            seeds = [k for k in by_set[best] if k in by_set[name]]
            diffs = [by_set[best][k] - by_set[name][k] for k in seeds]
            lo, hi = bootstrap_ci([diffs], reps=reps, seed=0)
            s["paired_diff_from_best"] = {
                "best": best,
                "tracks": len(diffs),
                "mean": round(float(np.mean(diffs)), 2),
                "ci95": [round(lo, 2), round(hi, 2)],
            }
    return out


def ranking(summary: dict[str, Any], candidates: tuple[str, ...] = CANDIDATES) -> str:
    """The best candidate by mean return, the others, and whose 95 % CIs overlap the best's."""
    cands = [c for c in candidates if c in summary]
    best = max(cands, key=lambda c: summary[c]["mean_return"])  # the first on ties
    b = summary[best]
    lo, hi = b["ci95"]
    rest = [c for c in cands if c != best]
    overlap = [c for c in rest if summary[c]["ci95"][1] >= lo and summary[c]["ci95"][0] <= hi]
    apart = [c for c in rest if c not in overlap]
    text = (
        f"highest through {best} (mean {b['mean_return']:.1f}, 95% CI [{lo:.1f}, {hi:.1f}], "
        f"env laps {b['laps_completed_text']}, 95%-rule laps {b['laps_95_text']}); "
        + ", ".join(f"{c} {summary[c]['mean_return']:.1f}" for c in rest)
    )
    if overlap:
        text += f"; its CI overlaps {', '.join(overlap)}"
    if apart:
        text += f"; {'and ' if overlap else ''}lies above the CI of {', '.join(apart)}"
    paired = [(c, summary[c].get("paired_diff_from_best")) for c in rest]
    paired = [(c, p) for c, p in paired if p]
    if paired:
        text += f"; per-track paired {best} minus each (95% CI): " + ", ".join(
            f"{c} {p['mean']:+.1f} [{p['ci95'][0]:+.1f}, {p['ci95'][1]:+.1f}]" for c, p in paired
        )
        sure = [c for c, p in paired if p["ci95"][0] > 0]
        text += f" (above 0 for {', '.join(sure)})" if sure else " (none above 0)"
    return text


def conclusion(
    shared: dict[str, Any],
    per_set: dict[str, Any] | None = None,
    candidates: tuple[str, ...] = CANDIDATES,
) -> str:
    """One line from the summaries: the shared controller's ranking, then the per-set one."""
    n = next(iter(shared.values()))["tracks"]
    text = f"On {n} pilot track{'s' * (n != 1)} the scripted controller (one parameter set) scores "
    text += ranking(shared, candidates)
    if per_set:
        text += f". With each set's own tuned parameters: {ranking(per_set, candidates)}"
        if REFERENCE in per_set:
            ref = per_set[REFERENCE]["mean_return"]
            text += f"; the exact continuous command (reference) scores {ref:.1f}"
    return text + "."


def _versions() -> dict[str, str]:
    import Box2D
    import gymnasium

    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "gymnasium": gymnasium.__version__,
        "box2d": getattr(Box2D, "__version__", "unknown"),
        "git_commit": commit,
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tracks", type=int, default=10, help="pilot tracks (default 10)")
    ap.add_argument("--tuning-tracks", type=int, default=3, help="tuning tracks (default 3)")
    ap.add_argument("--out", default=str(ROOT / "results/carracing/action_set_pilot.json"))
    ap.add_argument("--no-tune", action="store_true", help="skip tuning: the default Params")
    ap.add_argument("--max-decisions", type=int, default=None, help="cut episodes (tests only)")
    ap.add_argument(
        "--candidates",
        nargs="+",
        default=list(CANDIDATES),
        metavar="SET",
        help=f"the sets to compare (default: {' '.join(CANDIDATES)}); 'discrete' or a "
        "name in dqnlib.carracing.ACTION_SETS",
    )
    ap.add_argument(
        "--grid",
        nargs="+",
        default=[],
        metavar="KEY=V1,V2",
        help="replace the tuning grid's values of KEY (a Params field), or add KEY",
    )
    args = ap.parse_args(argv)
    if args.tracks < 1 or args.tuning_tracks < 1:
        ap.error("--tracks and --tuning-tracks must be >= 1")
    candidates = tuple(dict.fromkeys(args.candidates))
    for c in candidates:
        if c != "discrete" and c not in ACTION_SETS:
            ap.error(f"--candidates: unknown set {c!r}; valid: discrete, {', '.join(ACTION_SETS)}")
    grid = dict(TUNING_GRID)
    fields = set(Params.__dataclass_fields__)
    for item in args.grid:
        key, _, values = item.partition("=")
        if key not in fields or not values:
            ap.error(f"--grid {item!r}: want KEY=V1,V2,... with KEY one of {sorted(fields)}")
        try:
            grid[key] = tuple(float(v) for v in values.split(","))
        except ValueError:
            ap.error(f"--grid {item!r}: the values must be numbers")

    t0 = time.time()
    tuning_seeds = [TUNING_SEED_BASE + j for j in range(args.tuning_tracks)]
    pilot_seeds = [PILOT_SEED_BASE + i for i in range(args.tracks)]
    floor = max(EVAL_SEED_BASE, VALIDATION_SEED_BASE) + 10**8  # the project's seeds stay below
    if set(tuning_seeds) & set(pilot_seeds) or min(tuning_seeds + pilot_seeds) < floor:
        raise ValueError("pilot and tuning seeds must be disjoint from each other and the rest")
    pilot = Pilot(args.max_decisions)
    try:
        if args.no_tune:
            shared, trials = Params(), []
            per_set = {name: shared for name in (*candidates, REFERENCE)}
            note = "--no-tune: the default parameters, untuned"
        else:
            shared, per_set, trials = tune(pilot, tuning_seeds, grid, candidates)
            note = (
                "tuned once, before the pilot, by one grid search on the tuning tracks (never on "
                "the pilot tracks); 'shared': the grid point with the best mean over the "
                "candidates' mean returns, run unchanged for every set (the primary result); "
                "'per_set': each set's (and the reference's) own best grid point, a sensitivity "
                "check"
            )
        print(f"shared parameters: {asdict(shared)}", flush=True)
        blocks: dict[str, list[dict[str, Any]]] = {"shared": [], "per_set": []}
        for block, names in (("shared", candidates), ("per_set", (*candidates, REFERENCE))):
            for name in names:
                params = shared if block == "shared" else per_set[name]
                for s in pilot_seeds:
                    row = {"tuning": block, **pilot.episode(name, s, params)}
                    blocks[block].append(row)
                    print(
                        f"{block:>8} {name:>16} {s}: return {row['return']:7.1f}  tiles "
                        f"{row['tiles_fraction']:.3f}  frames {row['frames']:4d}  "
                        f"lap {row['lap_completed']} 95%-rule lap {row['lap_95_frames']}",
                        flush=True,
                    )
        episodes = len(pilot.cache)
    finally:
        pilot.close()
    summary = {block: summarize(rows, candidates=candidates) for block, rows in blocks.items()}
    result = {
        "description": (
            "Issue 12 pilot: a scripted pure-pursuit driver with privileged state (car pose and "
            "speed, track centre line), no learning, mapped to the nearest action of each "
            "candidate set; the return is the env's own"
        ),
        "settings": {
            "controller_shared": asdict(shared),
            "controller_per_set": {name: asdict(p) for name, p in per_set.items()},
            "controller_doc": " ".join(Params.__doc__.split()),
            "brake_max": BRAKE_MAX,
            "mapping": "nearest action: min of steer_weight*dsteer^2 + dgas^2 + dbrake^2",
            "laps": (
                "lap_completed: the env ended the episode as a finished lap (Gymnasium 1.4 checks "
                "lap_complete_percent only on a tile's first visit, so in practice: every tile "
                "visited; Gymnasium issue #1269); lap_95: the car drove over the start line with "
                "more than lap_complete_percent of the tiles visited (seen at decision "
                "boundaries from the nearest waypoint) or the env ended a lap, lap_95_frames the "
                "frames used until then; frames to finish: mean over the finished laps"
            ),
            "candidates": {c: action_table(c).tolist() for c in candidates},
            "reference": f"{REFERENCE}: the exact desired command through the continuous env",
            "pilot_seeds": pilot_seeds,
            "tuning": {"note": note, "seeds": tuning_seeds, "grid": grid, "trials": trials},
            "env": dict(ENV_SETTINGS),
            "max_decisions": args.max_decisions,
            "bootstrap": "percentile CI, 10000 resamples of the tracks, rng seed 0",
            "versions": _versions(),
            "episodes_run": episodes,
            "wall_seconds": round(time.time() - t0, 1),
        },
        "rows": blocks,
        "summary": summary,
        "conclusion": conclusion(summary["shared"], summary["per_set"], candidates),
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n")
    for block, summ in summary.items():
        for name, s in summ.items():
            print(
                f"{block:>8} {name:>16}: mean {s['mean_return']:7.1f} CI [{s['ci95'][0]:.1f}, "
                f"{s['ci95'][1]:.1f}]  laps {s['laps_completed_text']}  "
                f"frames to finish {s['mean_frames_to_finish']}  95%-rule laps "
                f"{s['laps_95_text']} at {s['mean_frames_to_lap_95']}"
            )
    print(result["conclusion"])
    print(f"wrote {out}")
    return result


if __name__ == "__main__":
    main()
