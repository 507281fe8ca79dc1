"""Why the 900 recipe's test episodes time out: laps that leave tiles behind, or slow laps.

CarRacing-v3 means to end an episode when the lap is finished: the car touches the start tile
with more than ``lap_complete_percent`` (95 %) of the tiles visited. But the check runs only
when a tile is visited for the first time, and the car starts on tile 0, which reset already
marks visited (Gymnasium issue #1269, open at Gymnasium 1.2): coming round never fires it,
and an episode ends early only when every tile is visited. A car that comes round with even
one tile missed drives on into a second lap, and the 1000-frame limit ends the episode. So a
time-out is either a lap that *left tiles behind* (a corner cut, a spin off the road) or a
*slow* lap (the car has not come round by frame 1000). This script measures which.

It replays a run's test episodes (its 'best' policy, greedy, on the same 100 static test
tracks and the same env as its ``eval_200.json``, on one torch thread as the campaign's test;
it counts the returns that come out equal: another machine or thread count can round a
near-tie of two Q-values the other way) and records per decision the tiles visited and the
car's place along the track (the index of the nearest track point). An episode's *first pass*
is the decision at which the car, having been past the track's middle, comes back near its
start; the tiles visited then, and the missed ones in runs of consecutive tiles, tell the
kinds apart. It also records which
tiles each reset leaves visited (the bug above: tile 0 among them).

    python experiments/lap_analysis.py                 # -> results/carracing/lap_analysis_900.json
    python experiments/lap_analysis.py --runs part1_900/double-continuous-s0 --tracks 10
    python experiments/lap_analysis.py --add --out results/carracing/lap_analysis_tile_skip.json \
        --runs part1_900_levers/tile_skip=true-double-continuous-s1     # one more run into a file
    python experiments/lap_analysis.py --kind randomized --runs part1_900_rgb/double-continuous-s0 \
        --out results/carracing/lap_analysis_rgb.json       # a run's random-colour test tracks

About 3 minutes per run on an idle core (100 episodes of up to 250 decisions).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dqnlib.carracing import eval_env_config, make_carracing  # noqa: E402
from dqnlib.evaluate import evaluate  # noqa: E402
from dqnlib.runs import load_json, load_policy, save_json  # noqa: E402

RESULTS = ROOT / "results" / "carracing"
RUNS = ("part1_900/double-continuous-s0", "part1_900/double-continuous-s1")
OUT = RESULTS / "lap_analysis_900.json"
NEAR_START = 5
"""Track points: the car is 'back at the start' within this many points of index 0."""


def missed_runs(visited: np.ndarray) -> list[int]:
    """Lengths of the runs of consecutive unvisited tiles (the track is a loop).

    >>> missed_runs(np.array([True, False, False, True, False, True]))
    [2, 1]
    >>> missed_runs(np.array([False, True, True, False]))  # wraps round: one run of 2
    [2]
    >>> missed_runs(np.array([True, True]))
    []
    """
    v = np.asarray(visited, bool)
    if v.all():
        return []
    if not v.any():
        return [len(v)]
    start = int(np.argmax(v))  # rotate so the loop starts on a visited tile
    v = np.roll(v, -start)
    runs, n = [], 0
    for x in v:
        if x:
            if n:
                runs.append(n)
            n = 0
        else:
            n += 1
    if n:
        runs.append(n)
    return runs


class Recorder:
    """The ``record`` hook of dqnlib.evaluate.evaluate: per episode, per decision, the tiles
    visited and the index of the track point nearest the car. ``env_fn`` builds the env with
    its reset marking the start of a new episode."""

    def __init__(self, cfg: dict):
        self.cfg, self.episodes, self._new = cfg, [], False

    def env_fn(self):
        env = make_carracing(**self.cfg)
        reset = env.reset

        def marked_reset(**kw):
            self._new = True
            return reset(**kw)

        env.reset = marked_reset
        return env

    def __call__(self, env, obs, info) -> None:
        u = env.unwrapped
        track = np.asarray([(x, y) for _, _, x, y in u.track])
        place = int(np.argmin(((track - np.asarray(u.car.hull.position)) ** 2).sum(1)))
        step = {"place": place, "visited": np.array([t.road_visited for t in u.road], bool)}
        if self._new:
            self.episodes.append({"n": len(track), "steps": []})
            self._new = False
        self.episodes[-1]["steps"].append(step)


KINDS = ("finished", "off playfield", "left tiles", "slow", "other")
"""An episode ended early with every tile ('finished') or without ('off playfield': the car left
it, -100), or ran to the limit having come round with tiles missed ('left tiles'), never come
round ('slow'), or come round with every tile ('other': none expected)."""


def kind_of(e: dict) -> str:
    """The episode's kind (KINDS) from its summary fields."""
    if e["finished"]:
        return "finished" if e["final_tiles"] == 1.0 else "off playfield"
    if "first_pass_tiles" not in e:
        return "slow"
    return "left tiles" if e["first_pass_tiles"] < 1.0 else "other"


def summarise(ep: dict, ret: float, length: int, max_len: int) -> dict:
    """One episode: ended early or not, the first pass (decision, tile share, missed runs),
    the tiles at the end and at reset, and its kind (kind_of)."""
    steps, n = ep["steps"], ep["n"]
    places = np.array([s["place"] for s in steps])
    halfway = np.flatnonzero(places > n // 2)
    first = None
    if halfway.size:
        back = np.flatnonzero((np.arange(len(places)) > halfway[0]) & (places < NEAR_START))
        first = int(back[0]) if back.size else None
    out = {"return": ret, "decisions": length, "finished": length < max_len}
    if first is not None:
        v = steps[first]["visited"]
        runs = missed_runs(v)
        out |= {"first_pass_decision": first, "first_pass_tiles": float(v.mean()),
                "missed_runs": len(runs), "longest_missed_run": max(runs, default=0)}  # fmt: skip
    out["final_tiles"] = float(steps[-1]["visited"].mean())
    out["visited_at_reset"] = [int(i) for i in np.flatnonzero(steps[0]["visited"])]
    out["kind"] = kind_of(out)
    return out


def counts(eps: list[dict]) -> dict:
    """A run's figures from its episodes' summaries: per kind the episodes and mean return,
    and the medians of the first pass."""
    kinds = {k: [e for e in eps if e["kind"] == k] for k in KINDS}
    fin, left = kinds["finished"], kinds["left tiles"]

    def median(rows, key):
        vals = [e[key] for e in rows if key in e]
        return float(np.median(vals)) if vals else None

    return {
        "episodes_with_tile_0_visited_at_reset": sum(0 in e["visited_at_reset"] for e in eps),
        "kinds": {
            k: {
                "episodes": len(v),
                "mean_return": float(np.mean([e["return"] for e in v])) if v else None,
            }
            for k, v in kinds.items()
        },  # fmt: skip
        "finished_first_pass_decisions_median": median(fin, "first_pass_decision"),
        "left_first_pass_decisions_median": median(left, "first_pass_decision"),
        "left_first_pass_tiles_median": median(left, "first_pass_tiles"),
        "left_longest_missed_run_median": median(left, "longest_missed_run"),
    }


def analyse(run: str, tracks: int, kind: str = "static") -> dict:
    """One run's test episodes of ``kind`` (eval_200.json's "static" or "randomized" tracks,
    the first ``tracks``) replayed and summarised."""
    d = RESULTS / run
    meta = load_json(d / "config.json")
    ev = load_json(d / "eval_200.json")[kind]
    seeds = ev["seeds"][:tracks]
    cfg = eval_env_config({k: v for k, v in meta["env"].items() if k != "name"},
                          kind == "randomized")  # fmt: skip
    rec = Recorder(cfg)
    res = evaluate(load_policy(d, "best"), rec.env_fn, seeds, record=rec)
    same = [a == b for a, b in zip(res["returns"], ev["returns"], strict=False)]
    if len(rec.episodes) != len(seeds):
        raise RuntimeError(f"{run}: recorded {len(rec.episodes)} episodes for {len(seeds)}")
    max_len = int(np.ceil(1000 / int(cfg.get("action_repeat", 4))))
    probe = make_carracing(**cfg).unwrapped
    rows = zip(rec.episodes, res["returns"], res["lengths"], strict=True)
    eps = [summarise(e, r, n, max_len) for e, r, n in rows]
    return {
        "run": run,
        "policy": "best",
        "colours": kind,
        "tracks": len(seeds),
        "seeds": seeds,
        # the replay plays the same policy on the same tracks; a machine or thread count
        # other than the test's can round a near-tie of two Q-values the other way, and the
        # episode then takes another course: counted here, never hidden
        "returns_equal_to_eval_200": sum(same),
        "eval_200_mean": float(np.mean(ev["returns"][: len(seeds)])),
        "replay_mean": float(np.mean(res["returns"])),
        "lap_complete_percent": probe.lap_complete_percent,
        **counts(eps),
        "episodes": eps,
    }


def recount(path: Path) -> dict:
    """An output file's kinds and figures derived again from its episode summaries (after a
    change to kind_of or counts; no replay)."""
    data = load_json(path)
    for r in data["runs"]:
        for e in r["episodes"]:
            e["kind"] = kind_of(e)
        r.update(counts(r["episodes"]))
        r.pop("finished_final_tiles_min", None)  # an earlier version's field
    return data


def add_run(runs: list[dict], new: dict) -> list[dict]:
    """``runs`` with ``new`` in the place of the run of its name, or after them.

    >>> add_run([{"run": "a", "x": 1}, {"run": "b"}], {"run": "a", "x": 2})
    [{'run': 'a', 'x': 2}, {'run': 'b'}]
    >>> add_run([{"run": "a"}], {"run": "c"})
    [{'run': 'a'}, {'run': 'c'}]
    """
    names = [r["run"] for r in runs]
    if new["run"] in names:
        return [new if r["run"] == new["run"] else r for r in runs]
    return [*runs, new]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", nargs="+", default=list(RUNS), help="<campaign>/<run> under "
                   "results/carracing/, each with an eval_200.json")  # fmt: skip
    p.add_argument("--tracks", type=int, default=100, help="the first N of its test tracks")
    p.add_argument("--kind", choices=("static", "randomized"), default="static",
                   help="which of eval_200.json's test tracks: static colours (default) or "
                   "random colours")  # fmt: skip
    p.add_argument("--out", type=Path, default=OUT)
    p.add_argument("--add", action="store_true", help="keep --out's other runs and replay "
                   "only --runs into it (one already there is replaced in its place)")  # fmt: skip
    p.add_argument("--recount", action="store_true", help="derive the kinds and figures of "
                   "--out again from its episode summaries, without replaying")  # fmt: skip
    a = p.parse_args(argv)
    if a.recount:
        if not a.out.exists():
            p.error(f"--recount: {a.out} does not exist (run without --recount first)")
        save_json(a.out, recount(a.out))
        print(f"recounted {a.out}")
        return 0
    import torch

    torch.set_num_threads(1)  # as the campaign's test evaluation ran
    if a.tracks < 1:
        p.error(f"--tracks must be at least 1, not {a.tracks}")
    for run in a.runs:
        if not (RESULTS / run / "eval_200.json").exists():
            p.error(f"{RESULTS / run}: no eval_200.json (a tested run of results/carracing/)")
    out = {"runs": []}
    if a.add:
        if not a.out.exists():
            p.error(f"--add: {a.out} does not exist (run without --add first)")
        out = load_json(a.out)
    for run in a.runs:
        r = analyse(run, a.tracks, a.kind)
        out["runs"] = add_run(out["runs"], r)
        k = r["kinds"]
        print(f"{run}: " + ", ".join(f"{name} {v['episodes']}" for name, v in k.items())
              + f"; {r['returns_equal_to_eval_200']} of {r['tracks']} returns equal to "
              "eval_200.json's", flush=True)  # fmt: skip
        save_json(a.out, out)  # after each run: a stop keeps the runs done
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
