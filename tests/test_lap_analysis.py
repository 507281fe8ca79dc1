"""experiments/lap_analysis.py: the kinds of test episode, from hand-made tile records."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
N = 20  # tiles and track points
MAX = 250  # decisions in a 1000-frame episode at action repeat 4


@pytest.fixture(scope="module")
def la():
    spec = importlib.util.spec_from_file_location(
        "lap_analysis", ROOT / "experiments" / "lap_analysis.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    yield mod
    sys.modules.pop(spec.name, None)


def episode(places, missed=()):
    """One step per place; each step visits the tile at its place unless listed in
    ``missed``; reset leaves tiles 0 and 1 visited (CarRacing-v3's)."""
    v = np.zeros(N, bool)
    v[[0, 1]] = True
    steps = [{"place": 0, "visited": v.copy()}]
    for p in places:
        if p not in missed:
            v[p] = True
        steps.append({"place": p, "visited": v.copy()})
    return {"n": N, "steps": steps}


def test_a_lap_that_left_a_tile_behind(la):
    ep = episode([*range(2, N), 0, 1, 2], missed={7})
    out = la.summarise(ep, 850.0, MAX, MAX)
    assert out["kind"] == "left tiles" and not out["finished"]
    assert out["first_pass_decision"] == N - 1  # the step back at place 0
    assert out["first_pass_tiles"] == pytest.approx((N - 1) / N)
    assert (out["missed_runs"], out["longest_missed_run"]) == (1, 1)
    assert out["visited_at_reset"] == [0, 1]


def test_a_finished_a_slow_and_a_full_lap_that_ran_on(la):
    assert la.summarise(episode([*range(2, N), 0]), 930.0, 180, MAX)["kind"] == "finished"
    # ended early without every tile: the car left the playfield
    assert la.summarise(episode(range(2, 9)), -40.0, 30, MAX)["kind"] == "off playfield"
    slow = la.summarise(episode(range(2, 9)), 300.0, MAX, MAX)
    assert slow["kind"] == "slow" and "first_pass_decision" not in slow
    assert la.summarise(episode([*range(2, N), 0]), 900.0, MAX, MAX)["kind"] == "other"


def test_missed_runs_wrap_round_the_loop(la):
    v = np.ones(N, bool)
    v[[N - 1, 0, 5, 6, 7]] = False
    assert sorted(la.missed_runs(v)) == [2, 3]


def test_recount_derives_the_kinds_again_from_the_summaries(la, tmp_path):
    import json

    eps = [la.summarise(episode([*range(2, N), 0]), 930.0, 180, MAX),
           la.summarise(episode(range(2, 9)), -40.0, 30, MAX)]  # fmt: skip
    for e in eps:
        e["kind"] = "finished"  # as an earlier version counted every early end
    path = tmp_path / "lap.json"
    path.write_text(json.dumps({"runs": [{"run": "x", "episodes": eps}]}))
    r = la.recount(path)["runs"][0]
    assert [e["kind"] for e in r["episodes"]] == ["finished", "off playfield"]
    assert r["kinds"]["finished"]["episodes"] == 1
    assert r["kinds"]["off playfield"] == {"episodes": 1, "mean_return": -40.0}


def test_add_replays_only_the_named_runs_into_the_file(la, tmp_path, monkeypatch):
    import json

    for run in ("c/a", "c/b", "c/n"):
        (tmp_path / run).mkdir(parents=True)
        (tmp_path / run / "eval_200.json").write_text("{}")
    replayed = []

    def analyse(run, tracks, kind):
        assert kind == "static"  # the default
        replayed.append(run)
        return {"run": run, "tracks": tracks, "new": True, "returns_equal_to_eval_200": tracks,
                "kinds": {"finished": {"episodes": tracks}}}  # fmt: skip

    monkeypatch.setattr(la, "RESULTS", tmp_path)
    monkeypatch.setattr(la, "analyse", analyse)
    out = tmp_path / "lap.json"
    with pytest.raises(SystemExit):  # nothing to add to yet
        la.main(["--add", "--out", str(out), "--runs", "c/a"])
    out.write_text(json.dumps({"runs": [{"run": "c/a"}, {"run": "c/b"}]}))
    assert la.main(["--add", "--out", str(out), "--runs", "c/n", "c/a", "--tracks", "3"]) == 0
    assert replayed == ["c/n", "c/a"]
    runs = json.loads(out.read_text())["runs"]
    # c/a replaced in its place, c/b kept unreplayed, c/n after them
    assert [(r["run"], r.get("new", False)) for r in runs] == [
        ("c/a", True), ("c/b", False), ("c/n", True)]  # fmt: skip
    # without --add the file holds just the runs named
    assert la.main(["--out", str(out), "--runs", "c/b", "--tracks", "2"]) == 0
    assert [r["run"] for r in json.loads(out.read_text())["runs"]] == ["c/b"]


def test_analyse_replays_the_kind_of_tracks_it_is_asked_for(la, tmp_path, monkeypatch):
    """--kind randomized: the random-colour test tracks' seeds and returns of eval_200.json,
    replayed in the evaluation twin with random colours (static: without)."""
    import json

    d = tmp_path / "c" / "r"
    d.mkdir(parents=True)
    env = {"name": "carracing", "action_repeat": 4, "randomize": False}
    (d / "config.json").write_text(json.dumps({"env": env}))
    ev = {"static": {"seeds": [1, 2], "returns": [10.0, 20.0]},
          "randomized": {"seeds": [7, 8, 9], "returns": [930.0, -40.0, 5.0]}}  # fmt: skip
    (d / "eval_200.json").write_text(json.dumps(ev))
    seen = {}

    class Rec:
        def __init__(self, cfg):
            seen["cfg"], self.env_fn = cfg, None
            self.episodes = [episode([*range(2, N), 0]), episode(range(2, 9))]

    def evaluate(policy, env_fn, seeds, record):
        seen["seeds"] = seeds
        return {"returns": [930.0, -40.0], "lengths": [180, 30]}

    class Probe:
        lap_complete_percent = 0.95

    monkeypatch.setattr(la, "RESULTS", tmp_path)
    monkeypatch.setattr(la, "Recorder", Rec)
    monkeypatch.setattr(la, "evaluate", evaluate)
    monkeypatch.setattr(la, "load_policy", lambda d, which: None)
    monkeypatch.setattr(la, "make_carracing", lambda **cfg: type("E", (), {"unwrapped": Probe}))
    r = la.analyse("c/r", 2, "randomized")
    assert seen["seeds"] == [7, 8] and seen["cfg"]["randomize"] is True
    assert r["colours"] == "randomized" and r["eval_200_mean"] == pytest.approx(445.0)
    assert r["returns_equal_to_eval_200"] == 2
    assert [e["kind"] for e in r["episodes"]] == ["finished", "off playfield"]
    la.analyse("c/r", 2)
    assert seen["seeds"] == [1, 2] and seen["cfg"]["randomize"] is False
