"""What kills the tail of the best CarRacing agents: their worst test episodes, replayed.

The adopted static-colour agents (part1_900_levers, ``tile_skip=true``, seeds 0-4) and the
random-colour RGB agents (part1_900_rgb, ``double-continuous``) average near 900 on their test
tracks, but a few episodes end far below. This script takes, from each run's committed
``eval_200.json``, the *tail*: the episodes with a return below ``CATASTROPHIC`` (500) and the
worst ``TAIL`` (5 %) of the group's pooled episodes. It reports the CVaR-5 % (the mean of the
worst 5 % of episodes) pooled and per run, then replays exactly those episodes: the run's
'best' policy, greedy, on the same test track (same seed, same env config as the test,
``eval_env_config``; static colours for tile_skip, random colours for RGB), on one torch thread
as the test ran, through experiments/lap_analysis.py's recorder. It counts the replayed returns
equal to the committed ones (another machine or thread count can round a near-tie of two
Q-values the other way, and the episode then takes another course).

Per decision it records the car's speed (hull linear velocity norm), angular velocity,
heading against the track direction, the action's steer, gas and brake, whether the car is on
grass (no wheel touches a tile), its place along the track (nearest track point), the tiles
visited and the score. ``classify`` then finds
the car's *excursions* off course: each starts at the first of ``OFF_MIN`` or more decisions
in a row on grass, or where the moving car comes to point ``REVERSED`` degrees or more off the
track direction, and lasts until the car is back on course (on the road, facing the right way,
past the place it went wrong). The *decisive* excursion, the one that lost the most decisions,
gives the episode's ``onset`` (its first decision), what set it off (``trigger``) and what cost
the return afterwards (``outcome``):

* trigger ``spin-out``: entering at ``FAST`` speed or more, the car rotates (``|omega|`` at
  least ``SPIN_OMEGA``) until it points ``REVERSED`` degrees or more off the track direction;
  ``missed the bend``: it goes off without turning (``|omega|`` below ``STRAIGHT_OMEGA`` all
  through the ``PRE`` decisions before); ``ran wide``: it goes off at ``FAST`` speed or more,
  otherwise; ``drove off``: it goes off below ``FAST``; ``none``: no excursion (a lap with
  short corner cuts, or a slow lap: lap_analysis's kinds tell them apart).
* outcome ``left the playfield`` (the env ends the episode, -100); ``kept leaving the road``
  (``REPEAT_MIN`` or more excursions, none of which lost half of their decisions);
  ``stopped`` (``STOP_MIN`` or more decisions in a row below ``STOP_SPEED``); ``drove
  backwards`` (the car's place goes back ``BACK_MIN`` track points or more and it drives on the
  road facing the wrong way for ``WRONG_WAY_MIN`` decisions or more); ``lost on grass`` (never
  back on course, mostly on grass: wandering or circling); ``other`` (never back on course,
  none of these); ``slow recovery`` / ``quick recovery`` (back on course after
  ``SLOW_RECOVERY`` decisions or more / fewer).

Beside them each episode's summary gives the bend at the onset (``corner_turn_deg``: the
track's turning, summed, from ``TURN_BEHIND`` points before the car to ``TURN_AHEAD`` after, and
the share of the track's places where it turns more), and for random colours the road's
contrast against the field (from colour_contrast_900.json, experiments/colour_contrast.py).

It writes per group a JSON (per-episode summaries of the tail; the per-decision traces of the
failed episodes: catastrophic, or never back on course; the counts) and a figure of frame
strips (the 96x96 RGB frames the car sees, around the onset) of a few failures of different
kinds.

    python experiments/failure_analysis.py             # both groups, the figure
    python experiments/failure_analysis.py --groups rgb --no-figure

About 1.5 s per replayed episode on one core (45 episodes, then the figure's 4 again): about
2-3 minutes in all, most of it the replay.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "experiments"))

from lap_analysis import Recorder, summarise  # noqa: E402

from dqnlib.carracing import ACTION_SETS, eval_env_config  # noqa: E402
from dqnlib.evaluate import evaluate  # noqa: E402
from dqnlib.runs import load_json, load_policy, save_json  # noqa: E402

RESULTS = ROOT / "results" / "carracing"
FIGURE = ROOT / "report" / "figures" / "failures_strips.png"
CONTRAST = RESULTS / "colour_contrast_900.json"
GROUPS = {
    "tile_skip": ("part1_900_levers", "tile_skip=true-double-continuous-s", "static"),
    "rgb": ("part1_900_rgb", "double-continuous-s", "randomized"),
}
"""Per group: the campaign folder, the run names' prefix (then the seed), the test tracks."""

CATASTROPHIC = 500.0
"""A test return below this is a catastrophic episode (the agents average about 900)."""
TAIL = 0.05
"""The share of worst episodes in the tail and the CVaR."""

OFF_MIN = 5
"""Decisions in a row on grass that count as leaving the road (shorter: a corner cut)."""
REVERSED = 90.0
"""Degrees between the car's heading and the track's direction: across the track or worse."""
SPIN_OMEGA = 2.5
"""Rad/s: the hull's angular velocity that, with a heading past REVERSED, makes a spin."""
FAST = 70.0
"""Speed (the hull's velocity norm; about 100 at full gas on a straight) counted as fast."""
PRE, POST = 4, 8
"""Decisions before and after the onset looked at for the trigger."""
STOP_SPEED, STOP_MIN = 2.0, 25
"""Below this speed for this many decisions in a row (100 frames): stopped."""
BACK_MIN, WRONG_WAY_MIN = 15, 10
"""Drove backwards: the car's place goes back by BACK_MIN track points (about 3.5 units each)
or more, net, and it drives on the road facing the wrong way for WRONG_WAY_MIN decisions or
more."""
RECOVER_AHEAD = 5
"""Track points past the onset's place, on the road: back on course."""
TURN_BEHIND, TURN_AHEAD = 20, 10
"""Track points behind and ahead of the car over which the bend's turn is summed."""

STRAIGHT_OMEGA = 0.5
"""Rad/s: below this all through the PRE decisions before the onset, the car left the road
going straight (it did not steer into the bend)."""
REPEAT_MIN = 3
"""Excursions in an episode, none of which lost half of all their decisions: it kept leaving
the road."""
SLOW_RECOVERY = 25
"""Decisions (100 frames) off course or more: a slow recovery."""

RECOVERED = ("slow recovery", "quick recovery")
TRIGGERS = ("spin-out", "ran wide", "missed the bend", "drove off", "none")
OUTCOMES = (
    "left the playfield",
    "stopped",
    "drove backwards",
    "lost on grass",
    "other",
    "kept leaving the road",
    "slow recovery",
    "quick recovery",
)


def tail_size(n: int, share: float = TAIL) -> int:
    """Episodes in the worst ``share`` of ``n`` (at least one).

    >>> tail_size(100), tail_size(500), tail_size(10)
    (5, 25, 1)
    """
    return max(1, math.ceil(n * share - 1e-9))


def cvar(returns, share: float = TAIL) -> float:
    """The mean of the worst ``share`` of the returns (CVaR).

    >>> cvar(range(100))  # the worst 5 of 0..99
    2.0
    >>> cvar([10.0, -5.0, 3.0], share=0.5)  # the worst 2
    -1.0
    """
    r = np.sort(np.asarray(list(returns), float))
    return float(r[: tail_size(len(r), share)].mean())


def group_runs(group: str) -> list[str]:
    """The group's runs (``<campaign>/<run>``), in seed order, those with an eval_200.json."""
    campaign, prefix, _ = GROUPS[group]
    found = sorted((RESULTS / campaign).glob(prefix + "*"), key=lambda p: p.name)
    return [f"{campaign}/{p.name}" for p in found if (p / "eval_200.json").exists()]


def tail_table(group: str, evals: dict[str, dict] | None = None) -> dict:
    """From the committed test files: CVaR pooled and per run, and the tail's episodes.

    ``evals`` maps a run to its eval_200.json's test (``{"seeds", "returns", "lengths"}``); by
    default read from the group's runs."""
    kind = GROUPS[group][2]
    if evals is None:
        evals = {r: load_json(RESULTS / r / "eval_200.json")[kind] for r in group_runs(group)}
    rows = [
        (float(ret), run, int(seed), int(n))
        for run, ev in evals.items()
        for ret, seed, n in zip(ev["returns"], ev["seeds"], ev["lengths"], strict=True)
    ]
    pooled = sorted(rows)
    worst = set(pooled[: tail_size(len(pooled))])
    tail = [
        {
            "run": run,
            "seed": seed,
            "eval_return": round(ret, 2),
            "decisions": n,
            "catastrophic": ret < CATASTROPHIC,
            "in_worst_5pc": (ret, run, seed, n) in worst,
        }
        for ret, run, seed, n in pooled
        if ret < CATASTROPHIC or (ret, run, seed, n) in worst
    ]
    return {
        "colours": kind,
        "test_episodes": len(rows),
        "mean": round(float(np.mean([r[0] for r in rows])), 2),
        "cvar_5pc": round(cvar(r[0] for r in rows), 2),
        "worst_5pc_episodes": tail_size(len(rows)),
        "catastrophic_episodes": sum(r[0] < CATASTROPHIC for r in rows),
        "per_run": {
            run: {
                "mean": round(float(np.mean(ev["returns"])), 2),
                "cvar_5pc": round(cvar(ev["returns"]), 2),
                "catastrophic": sum(x < CATASTROPHIC for x in ev["returns"]),
            }
            for run, ev in evals.items()
        },
        "tail": tail,
    }


class TraceRecorder(Recorder):
    """lap_analysis's Recorder (tiles visited, place along the track per decision) plus the
    car's state: velocity, angular velocity, heading, wheels on tiles, the action that led to
    the step, and (``frames``) the 96x96 RGB frame the car sees."""

    def __init__(self, cfg: dict, frames: bool = False):
        super().__init__(cfg)
        self.frames, self.action = frames, None

    def __call__(self, env, obs, info) -> None:
        new = self._new
        super().__call__(env, obs, info)
        u = env.unwrapped
        car, ep = u.car, self.episodes[-1]
        if new:
            ep["track"] = np.asarray([(x, y) for _, _, x, y in u.track])
            self.action = None
        ep["steps"][-1] |= {
            "velocity": tuple(car.hull.linearVelocity),
            "omega": float(car.hull.angularVelocity),
            "forward": tuple(car.hull.GetWorldVector((0, 1))),
            "grass": all(len(w.tiles) == 0 for w in car.wheels),
            "tiles": int(u.tile_visited_count),
            "score": float(u.reward),
            "action": self.action,
        }
        if self.frames:
            ep["steps"][-1]["frame"] = np.array(u.state, np.uint8)

    def acting(self, policy):
        """``policy``'s greedy action, noted for the next step's record."""

        def act(obs):
            self.action = int(policy.act(obs))
            return self.action

        return act


def replay(run: str, kind: str, seeds: list[int], frames: bool = False) -> tuple[list, dict]:
    """``run``'s 'best' policy on its test tracks ``seeds`` (``kind``: static or randomized
    colours), as the test ran: the recorded episodes and evaluate's result."""
    d = RESULTS / run
    meta = load_json(d / "config.json")
    cfg = eval_env_config(
        {k: v for k, v in meta["env"].items() if k != "name"}, kind == "randomized"
    )
    rec = TraceRecorder(cfg, frames)
    res = evaluate(rec.acting(load_policy(d, "best", device="cpu")), rec.env_fn, seeds, record=rec)
    if len(rec.episodes) != len(seeds):
        raise RuntimeError(f"{run}: recorded {len(rec.episodes)} episodes for {len(seeds)}")
    return rec.episodes, res


def _signed_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The signed angle in degrees from 2-D vectors ``a`` to ``b`` (row-wise)."""
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return np.degrees(np.arctan2(cross, (a * b).sum(1)))


def trace_of(ep: dict, action_set: list) -> dict[str, np.ndarray]:
    """Per decision (after the reset's record) of a recorded episode: the arrays classify reads
    (speed, omega, heading, grass, place, progress) and the rest that the JSON keeps."""
    steps, track = ep["steps"], ep["track"]
    n = len(track)
    tangent = np.roll(track, -1, 0) - track
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    place = np.array([s["place"] for s in steps])
    s = steps[1:]
    v = np.array([x["velocity"] for x in s])
    fwd = np.array([x["forward"] for x in s])
    t = tangent[place[1:]]
    act = np.array([action_set[x["action"]] for x in s], float)
    return {
        "speed": np.linalg.norm(v, axis=1),
        "heading": _signed_deg(t, fwd),
        "omega": np.array([x["omega"] for x in s]),
        "grass": np.array([x["grass"] for x in s], bool),
        "place": place[1:],
        "progress": progress_of(place[1:], n),
        "tiles": np.array([x["tiles"] for x in s]),
        "score": np.array([x["score"] for x in s]),
        "steer": act[:, 0],
        "gas": act[:, 1],
        "brake": act[:, 2],
    }


def runs_of(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, length) of each run of True.

    >>> runs_of(np.array([0, 1, 1, 0, 1], bool))
    [(1, 2), (4, 1)]
    """
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(int)))
    return [(int(a), int(b - a)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def starts(tr: dict) -> list[int]:
    """Decisions at which the car may be going wrong: the first of each OFF_MIN or more
    decisions in a row on grass, and the first of each run of decisions at which the moving car
    points REVERSED degrees or more off the track direction."""
    off = [a for a, n in runs_of(tr["grass"]) if n >= OFF_MIN]
    back = [a for a, _ in runs_of((np.abs(tr["heading"]) >= REVERSED) & (tr["speed"] > STOP_SPEED))]
    return sorted(set(off) | set(back))


def recovery(tr: dict, t: int) -> int | None:
    """The first decision after ``t`` at which the car is back on course: on the road, facing
    the right way (less than REVERSED degrees off) and RECOVER_AHEAD track points or more past
    where it was at ``t``; None if never."""
    ok = (
        (tr["progress"] >= tr["progress"][t] + RECOVER_AHEAD)
        & ~np.asarray(tr["grass"], bool)
        & (np.abs(tr["heading"]) < REVERSED)
    )
    ok[: t + 1] = False
    k = np.flatnonzero(ok)
    return int(k[0]) if k.size else None


def excursions(tr: dict, max_len: int | None = None) -> list[dict]:
    """The car's excursions off course: each from a ``starts`` decision (one inside an earlier
    excursion is part of it) to its ``recovery``, and the decisions it lost (to the time limit
    ``max_len`` if it never recovered; default: the episode's length)."""
    n = len(tr["speed"])
    limit = n if max_len is None else max_len
    out: list[dict] = []
    for t in starts(tr):
        if out and (out[-1]["recovered_at"] is None or t < out[-1]["recovered_at"]):
            continue
        r = recovery(tr, t)
        out.append({"onset": t, "recovered_at": r, "lost": (limit if r is None else r) - t})
    return out


def classify(tr: dict, ended_early: bool, max_len: int | None = None) -> dict:
    """The decisive excursion of an episode (the one that lost the most decisions; see
    ``excursions``), what set it off (``trigger``) and what cost the time (``outcome``), with
    the figures they rest on, from its trace (``trace_of``'s arrays; place, offset, score and
    the actions are not needed). ``ended_early``: the env ended the episode before the time
    limit (``max_len`` decisions; default: the trace's length)."""
    ex = excursions(tr, max_len)
    if not ex:
        return {"onset": None, "trigger": "none", "outcome": None, "excursions": 0}
    e = max(ex, key=lambda x: x["lost"])
    t0, r = e["onset"], e["recovered_at"]
    n = len(tr["speed"])
    entry = float(tr["speed"][max(0, t0 - PRE) : t0 + 1].max())
    omega = float(np.abs(tr["omega"][max(0, t0 - PRE) : t0 + POST + 1]).max())
    heading = float(np.abs(tr["heading"][t0 : t0 + POST + 1]).max())
    turning = float(np.abs(tr["omega"][max(0, t0 - PRE) : t0 + 1]).max())
    if entry >= FAST and omega >= SPIN_OMEGA and heading >= REVERSED:
        trigger = "spin-out"
    elif turning < STRAIGHT_OMEGA:
        trigger = "missed the bend"
    else:
        trigger = "ran wide" if entry >= FAST else "drove off"
    span = slice(t0, n if r is None else r)
    slow = tr["speed"][span] < STOP_SPEED
    stop = max((k for _, k in runs_of(slow)), default=0)
    back = float(tr["progress"][span].min() - tr["progress"][t0])
    grass = float(np.mean(tr["grass"][span]))
    wrong = ~tr["grass"][span] & (np.abs(tr["heading"][span]) >= REVERSED) & ~slow
    wrong_way = int(wrong.sum())
    total = sum(x["lost"] for x in ex)
    if r is None and ended_early:
        outcome = "left the playfield"
    elif len(ex) >= REPEAT_MIN and 2 * e["lost"] < total:
        outcome = "kept leaving the road"
    elif stop >= STOP_MIN:
        outcome = "stopped"
    elif back <= -BACK_MIN and wrong_way >= WRONG_WAY_MIN:
        outcome = "drove backwards"
    elif r is None:
        outcome = "lost on grass" if grass >= 0.5 else "other"
    else:
        outcome = "slow recovery" if r - t0 >= SLOW_RECOVERY else "quick recovery"
    return {
        "onset": t0,
        "trigger": trigger,
        "outcome": outcome,
        "excursions": len(ex),
        "recovered_after": None if r is None else r - t0,
        "decisions_lost": e["lost"],
        "decisions_lost_all_excursions": total,
        "entry_speed": round(entry, 1),
        "peak_omega": round(omega, 2),
        "peak_heading_deg": round(heading, 1),
        "turning_before": round(turning, 2),
        "longest_stop": stop,
        "track_points_back": round(back, 1),
        "wrong_way_on_road": wrong_way,
        "grass_share": round(grass, 3),
    }


def corner_turn(track: np.ndarray, place: int) -> float:
    """Degrees the track turns (absolute, summed) over the points from TURN_BEHIND before
    ``place`` to TURN_AHEAD after it: the bend the car is in, came out of or runs into."""
    idx = (place + np.arange(-TURN_BEHIND - 1, TURN_AHEAD + 1)) % len(track)
    seg = np.diff(track[idx], axis=0)
    return float(np.abs(_signed_deg(seg[:-1], seg[1:])).sum())


TRACE_ROUND = {
    "speed": 1,
    "heading": 0,
    "omega": 2,
    "grass": None,
    "place": None,
    "tiles": None,
    "score": 1,
    "steer": 1,
    "gas": 1,
    "brake": 1,
}
"""The per-decision columns the JSON keeps, and their decimals (None: integers)."""


def compact(tr: dict) -> dict[str, list]:
    """The trace as rounded columns for the JSON."""
    out = {}
    for k, dp in TRACE_ROUND.items():
        x = np.asarray(tr[k])
        out[k] = x.astype(int).tolist() if dp is None else np.round(x, dp).tolist()
        if dp == 0:
            out[k] = [int(v) for v in out[k]]
    out["track_points"] = int(tr["track_points"])
    return out


def progress_of(place, n: int) -> np.ndarray:
    """Track points driven along the loop of ``n`` points, net, from the start (point 0) to
    each place (forwards positive; one step is taken the short way round).

    >>> progress_of([2, 5, 1, 0, 9], 10).tolist()  # forwards, back 4, back 1, back 1 past 0
    [2, 5, 1, 0, -1]
    """
    place = np.concatenate([[0], np.asarray(place, int)])
    return np.cumsum((np.diff(place) + n // 2) % n - n // 2)


def trace_from_json(t: dict) -> dict[str, np.ndarray]:
    """A trace of the JSON (``compact``'s columns and ``track_points``) as classify's arrays."""
    tr = {k: np.asarray(t[k], bool if k == "grass" else float) for k in TRACE_ROUND}
    tr["progress"] = progress_of(t["place"], t["track_points"])
    return tr


def colours(seed: int) -> dict | None:
    """The random-colour track's road contrast (colour_contrast_900.json), with the share of
    the 100 test tracks whose RGB distance is lower; None if not there."""
    if not CONTRAST.exists():
        return None
    per = load_json(CONTRAST)["per_track"]
    row = next((t for t in per if t["seed"] == seed), None)
    if row is None:
        return None
    lower = sum(t["rgb_distance"] < row["rgb_distance"] for t in per) / len(per)
    return {
        "gray_contrast": row["gray_contrast"],
        "rgb_distance": row["rgb_distance"],
        "tracks_with_lower_rgb_distance": round(lower, 2),
    }


def analyse_episode(
    ep: dict, ret: float, length: int, max_len: int, row: dict, action_set: list, kind: str
) -> tuple[dict, dict]:
    """One replayed tail episode: its summary (the tail row, the replayed return, lap kind,
    classification, tiles at the onset and the end, the corner) and its trace."""
    tr = trace_of(ep, action_set)
    lap = summarise(ep, ret, length, max_len)
    c = classify(tr, length < max_len and lap["kind"] != "finished", max_len)
    n_tiles = len(ep["steps"][0]["visited"])
    out = {
        **row,
        "return": round(ret, 2),
        "equal_to_eval_200": ret == row["eval_return_full"],
        "lap_kind": lap["kind"],
        "final_tiles": round(lap["final_tiles"], 3),
        **c,
    }
    t0 = c["onset"]
    if t0 is not None:
        turns = np.array([corner_turn(ep["track"], i) for i in range(len(ep["track"]))])
        here = turns[int(tr["place"][t0])]
        span = slice(t0, None if c["recovered_after"] is None else t0 + c["recovered_after"])
        share = {k: round(float((tr[k][span] != 0).mean()), 2) for k in ("gas", "brake", "steer")}
        out |= {
            "tiles_at_onset": round(float(tr["tiles"][t0]) / n_tiles, 3),
            "score_at_onset": round(float(tr["score"][t0]), 1),
            "corner_turn_deg": round(here, 1),
            "track_places_with_sharper_turn": round(float(np.mean(turns > here)), 3),
            "action_share_until_recovery": share,
        }
    if kind == "randomized":
        out["colours"] = colours(row["seed"])
    return out, tr


def counts(eps: list[dict]) -> dict:
    """Per trigger, outcome and pair: how many episodes, for the catastrophic ones and for the
    whole tail."""

    def tally(rows):
        pair = {}
        for e in rows:
            k = e["trigger"] if e["outcome"] is None else f"{e['trigger']} -> {e['outcome']}"
            pair[k] = pair.get(k, 0) + 1
        return {
            "episodes": len(rows),
            "trigger": {t: sum(e["trigger"] == t for e in rows) for t in TRIGGERS},
            "outcome": {o: sum(e["outcome"] == o for e in rows) for o in OUTCOMES},
            "trigger_outcome": dict(sorted(pair.items(), key=lambda kv: -kv[1])),
        }

    return {"catastrophic": tally([e for e in eps if e["catastrophic"]]), "tail": tally(eps)}


def summary(c: dict) -> str:
    """The counts (``counts``) in a sentence or two."""

    def listed(d):
        return ", ".join(f"{k} {v}" for k, v in d.items() if v) or "none"

    cat, tail = c["catastrophic"], c["tail"]
    return (
        f"{cat['episodes']} catastrophic episodes (return below {CATASTROPHIC:g}): "
        f"{listed(cat['trigger_outcome'])}. The whole tail ({tail['episodes']} episodes): "
        f"triggers {listed(tail['trigger'])}; outcomes {listed(tail['outcome'])}."
    )


def analyse_group(group: str, log=print) -> tuple[dict, dict]:
    """The group's tail table, its episodes replayed and classified: the JSON and the traces
    (by (run, seed)) of the failed episodes."""
    table = tail_table(group)
    kind = table["colours"]
    full = {r: load_json(RESULTS / r / "eval_200.json")[kind] for r in group_runs(group)}
    by_run: dict[str, list[dict]] = {}
    for row in table["tail"]:
        ev = full[row["run"]]
        row["eval_return_full"] = ev["returns"][ev["seeds"].index(row["seed"])]
        by_run.setdefault(row["run"], []).append(row)
    eps, traces = [], {}
    t = time.time()
    for run, rows in by_run.items():
        meta = load_json(RESULTS / run / "config.json")
        action_set = ACTION_SETS[meta["env"].get("action_set") or "basic5"]
        max_len = math.ceil(1000 / int(meta["env"].get("action_repeat", 4)))
        rec, res = replay(run, kind, [r["seed"] for r in rows])
        for ep, ret, n, row in zip(rec, res["returns"], res["lengths"], rows, strict=True):
            e, tr = analyse_episode(ep, ret, n, max_len, row, action_set, kind)
            e.pop("eval_return_full")
            eps.append(e)
            if e["catastrophic"] or e["outcome"] not in (None, *RECOVERED):
                traces[(run, row["seed"])] = tr | {"track_points": len(ep["track"])}
        log(f"{group}: {run}: {len(rows)} episodes replayed ({time.time() - t:.0f} s)")
    table.pop("tail")
    if kind == "randomized" and any(e.get("colours") for e in eps):
        low = [e for e in eps if e["catastrophic"] and e["colours"]]
        low = [e for e in low if e["colours"]["tracks_with_lower_rgb_distance"] < 0.1]
        # the road hard to tell from the field even in colour: where the RGB runs fail
        table["catastrophic_on_the_10pc_lowest_rgb_distance_tracks"] = len(low)
    return {
        "what": f"the tail of {group}'s test episodes ({kind} colours): returns below "
        f"{CATASTROPHIC:g} and the pooled worst {TAIL:.0%}, replayed and classified",
        "command": "python experiments/failure_analysis.py",
        "thresholds": {
            "catastrophic_below": CATASTROPHIC,
            "tail_share": TAIL,
            "off_min": OFF_MIN,
            "reversed_deg": REVERSED,
            "spin_omega": SPIN_OMEGA,
            "fast": FAST,
            "pre": PRE,
            "post": POST,
            "stop_speed": STOP_SPEED,
            "stop_min": STOP_MIN,
            "back_min": BACK_MIN,
            "wrong_way_min": WRONG_WAY_MIN,
            "recover_ahead": RECOVER_AHEAD,
            "straight_omega": STRAIGHT_OMEGA,
            "repeat_min": REPEAT_MIN,
            "slow_recovery": SLOW_RECOVERY,
            "turn_behind": TURN_BEHIND,
            "turn_ahead": TURN_AHEAD,
        },
        **table,
        "replayed": len(eps),
        "replayed_returns_equal_to_eval_200": sum(e["equal_to_eval_200"] for e in eps),
        "replay_seconds": round(time.time() - t, 1),
        "summary": summary(counts(eps)),
        "counts": counts(eps),
        "episodes": eps,
        "trace_columns": "per decision k (0-based) of the failed episodes (catastrophic, or "
        "never back on course after the decisive excursion): the action chosen at k (steer, "
        "gas, brake) and the car after it: speed, heading off the track direction in degrees, "
        "omega (hull angular velocity, rad/s), on grass (1: no wheel on a tile), place "
        "(nearest of track_points track points), tiles visited, score (the env's running sum "
        "of rewards)",
        "traces": [{"run": r, "seed": s, **compact(tr)} for (r, s), tr in traces.items()],
    }, traces


OFFSETS = (-6, -4, -2, 0, 2, 4, 8, 16)
"""Decisions from the onset of the frames in a strip."""


def pick_strips(groups: dict[str, dict], k: int = 4) -> list[tuple[str, dict]]:
    """Up to ``k`` failed episodes, shared between the groups: per group the worst episode of
    each (trigger, outcome), catastrophic ones and the lowest returns first."""
    per = max(1, k // max(1, len(groups)))
    picked = []
    for g, d in groups.items():
        eps = sorted(
            (e for e in d["episodes"] if e["onset"] is not None),
            key=lambda e: (not e["catastrophic"], e["return"]),
        )
        mine, kinds = [], set()
        for e in eps:
            if (e["trigger"], e["outcome"]) not in kinds and len(mine) < per:
                mine.append(e)
                kinds.add((e["trigger"], e["outcome"]))
        mine += [e for e in eps if e not in mine][: per - len(mine)]
        picked += [(g, e) for e in mine]
    return picked[:k]


def strip_frames(group: str, e: dict) -> tuple[list[int], list[np.ndarray], dict, float]:
    """The episode replayed with frames: the decisions of the strip, their frames, the trace
    and the replayed return."""
    rec, res = replay(e["run"], GROUPS[group][2], [e["seed"]], frames=True)
    ep = rec[0]
    meta = load_json(RESULTS / e["run"] / "config.json")
    tr = trace_of(ep, ACTION_SETS[meta["env"].get("action_set") or "basic5"])
    n = len(ep["steps"]) - 1
    ks = sorted({min(n - 1, max(0, e["onset"] + o)) for o in OFFSETS})
    return ks, [ep["steps"][k + 1]["frame"] for k in ks], tr, res["returns"][0]


def describe(group: str, e: dict) -> str:
    """One line on a failure, for a caption."""
    seed = e["run"].rsplit("-s", 1)[-1]
    v, bend = e["entry_speed"], e["corner_turn_deg"]
    what = {
        "spin-out": f"spins out at speed {v:.0f} in a {bend:.0f}-degree bend",
        "ran wide": f"runs wide off the road at speed {v:.0f} in a {bend:.0f}-degree bend",
        "drove off": f"drives off the road at speed {v:.0f} in a {bend:.0f}-degree bend",
        "missed the bend": f"goes straight on at speed {v:.0f} where the road turns "
        f"{bend:.0f} degrees",
    }[e["trigger"]]
    then = {
        "left the playfield": "and drives on off the playfield (-100)",
        "stopped": f"then stands still for {e['longest_stop']} decisions",
        "drove backwards": f"then drives {-e['track_points_back']:.0f} track points the wrong way",
        "lost on grass": "then wanders on the grass without finding its way back",
        "other": "and does not get back on course",
        "kept leaving the road": f"and leaves the road {e['excursions']} times in all",
        "slow recovery": f"and is back on course only {e['recovered_after']} decisions later",
        "quick recovery": f"and is back on course {e['recovered_after']} decisions later",
    }[e["outcome"]]
    col = e.get("colours")
    tint = (
        ""
        if not col
        else f"; road-field RGB distance {col['rgb_distance']:.0f}, lower than "
        f"{1 - col['tracks_with_lower_rgb_distance']:.0%} of the test tracks"
    )
    return (
        f"{group} s{seed}, track {e['seed']} (return {e['return']:.0f}): at decision "
        f"{e['onset']} the car {what} ({e['tiles_at_onset']:.0%} of the tiles visited), "
        f"{then}{tint}."
    )


def draw_strips(groups: dict[str, dict], path: Path = FIGURE, k: int = 4, log=print) -> dict:
    """Frame strips of up to ``k`` failures (``pick_strips``) into ``path``: per row the frames
    the car sees at OFFSETS decisions from the onset. Returns the figure's caption and rows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    picks = pick_strips(groups, k)
    if not picks:
        return {}
    fig, axes = plt.subplots(
        len(picks), len(OFFSETS), figsize=(1.45 * len(OFFSETS), 1.75 * len(picks)), squeeze=False
    )
    rows = []
    for i, (g, e) in enumerate(picks):
        ks, frames, tr, ret = strip_frames(g, e)
        for j, ax in enumerate(axes[i]):
            ax.set_xticks([])
            ax.set_yticks([])
            if j >= len(ks):
                ax.axis("off")
                continue
            kk = ks[j]
            ax.imshow(frames[j], interpolation="nearest")
            grass = " grass" if tr["grass"][kk] else ""
            ax.set_title(
                f"k={kk} v={tr['speed'][kk]:.0f}\n{tr['heading'][kk]:+.0f}°{grass}", fontsize=7
            )
            if kk == e["onset"]:
                for s in ax.spines.values():
                    s.set_edgecolor("red")
                    s.set_linewidth(2)
        seed = e["run"].rsplit("-s", 1)[-1]
        axes[i][0].set_ylabel(
            f"{g} s{seed}\n{e['seed']}\n{e['trigger']} →\n{e['outcome']}", fontsize=7
        )
        rows.append(
            {
                "group": g,
                "run": e["run"],
                "seed": e["seed"],
                "decisions": ks,
                "return": e["return"],
                "replayed_again_equal": round(ret, 2) == e["return"],
                "description": describe(g, e),
            }
        )
        log(f"strip {i + 1}: {describe(g, e)}")
    fig.tight_layout(pad=0.3)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    caption = (
        "Failures of the best CarRacing agents on their test tracks, one per row: the 96x96 RGB "
        "frames the car sees (the view turns with the car, which always points up), k "
        "decisions into the episode (a decision is 4 env frames), around the moment the "
        "episode goes wrong (red: the onset, where the car leaves the road for at least "
        f"{OFF_MIN} decisions or comes to point {REVERSED:.0f} degrees or more off the track "
        "direction). Above each frame the speed (hull velocity; about 100 at full gas on a "
        "straight), the heading off the track direction and 'grass' when no wheel touches the "
        "road. " + " ".join(r["description"] for r in rows)
    )
    return {"path": str(path.relative_to(ROOT)), "caption": caption, "rows": rows}


def out_path(group: str) -> Path:
    return RESULTS / f"failures_{group}.json"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--groups", nargs="+", choices=list(GROUPS), default=list(GROUPS))
    p.add_argument("--no-figure", action="store_true", help="skip the frame strips")
    p.add_argument("--strips", type=int, default=4, help="failures in the figure (rows)")
    a = p.parse_args(argv)
    import torch

    torch.set_num_threads(1)  # as the campaign's test evaluation ran
    t = time.time()
    done = {}
    for g in a.groups:
        data, _ = analyse_group(g)
        done[g] = data
        save_json(out_path(g), data)
        c = data["counts"]["catastrophic"]
        print(
            f"{g}: CVaR-5% {data['cvar_5pc']}; {data['replayed_returns_equal_to_eval_200']} of "
            f"{data['replayed']} replayed returns equal; catastrophic "
            f"{c['trigger_outcome']}",
            flush=True,
        )
    if not a.no_figure:
        fig = draw_strips(done, FIGURE, a.strips)
        for g, data in done.items():
            data["figure"] = fig
            save_json(out_path(g), data)
    print(
        f"wrote {', '.join(str(out_path(g).relative_to(ROOT)) for g in done)} "
        f"({time.time() - t:.0f} s)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
