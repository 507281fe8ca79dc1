"""experiments/action_set_pilot.py: the mapping, the steering sign and the JSON, hand-checked."""

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def pilot():
    spec = importlib.util.spec_from_file_location(
        "action_set_pilot", ROOT / "experiments" / "action_set_pilot.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look the module up
    spec.loader.exec_module(mod)
    yield mod
    sys.modules.pop(spec.name, None)


def test_nearest_action_on_hand_worked_vectors(pilot):
    want = (0.9, 0.8, 0.0)
    # discrete: squared distances nothing 1.45, right 0.73, left 2.89, gas 1.17, brake 2.09
    assert pilot.nearest_action(want, pilot.action_table("discrete")) == 1
    # basic5: nothing 1.45, right (1, 0, 0) 0.65, left 4.25, gas (0, 1, 0) 0.85, brake 2.09
    assert pilot.nearest_action(want, pilot.action_table("basic5")) == 1
    # smooth7: [0.6, 0.2, 0] at 0.09 + 0.36 = 0.45 beats [1, 0, 0] (0.65) and [0, 0.5, 0] (0.90)
    assert pilot.nearest_action(want, pilot.action_table("smooth7")) == 4
    # grid9 (steer -1, 0, 1 x gas 0.5 / coast / brake 0.6): [1, 0.5, 0] at 0.01 + 0.09 = 0.10
    table = pilot.action_table("grid9")
    assert table[6].tolist() == [1.0, 0.5, 0.0]
    assert pilot.nearest_action(want, table) == 6
    # mostly gas: basic5's full gas (0.04 + 0.01 = 0.05)
    assert pilot.nearest_action((0.2, 0.9, 0.0), pilot.action_table("basic5")) == 3
    # the steering weight: (0.4, 0.7, 0) in the discrete set is gas at weight 1
    # (right 0.04 + 0.49 = 0.53, gas 0.16 + 0.25 = 0.41) and right at weight 4 (0.65 vs 0.89)
    disc = pilot.action_table("discrete")
    assert pilot.nearest_action((0.4, 0.7, 0.0), disc, 1.0) == 3
    assert pilot.nearest_action((0.4, 0.7, 0.0), disc, 4.0) == 1
    # ties go to the first row: (0.4, 0.5, 0) is 0.41 from both nothing and basic5's gas
    assert pilot.nearest_action((0.4, 0.5, 0.0), pilot.action_table("basic5")) == 0


def test_discrete_table_is_what_the_discrete_env_does(pilot):
    """Each discrete action moves the car like its row through the continuous env."""
    from dqnlib.carracing import make_carracing

    seq = [3] * 8 + [1] * 4 + [2] * 4 + [4] * 2 + [0] * 2
    poses = []
    for continuous in (False, True):
        env = make_carracing(continuous=continuous, action_set=None, **pilot.ENV_SETTINGS)
        inner = env
        if continuous:
            while not hasattr(inner, "table"):
                inner = inner.env
            inner.table = np.asarray(pilot.DISCRETE_ENV_ACTIONS, dtype=inner.table.dtype)
        env.reset(seed=pilot.PILOT_SEED_BASE)
        for a in seq:
            env.step(a)
        hull = env.unwrapped.car.hull
        poses.append([*hull.position, hull.angle])
        env.close()
    assert abs(poses[0][2] - poses[1][2]) < 1e-3  # float32 table rows: not bit-identical
    np.testing.assert_allclose(poses[0], poses[1], atol=1e-2)


def test_heading_error_sign_by_hand(pilot):
    # Angle 0: the car faces +y, its right is +x. The point (7, 9) from (10, 5) is 4 ahead and
    # 3 to the left: atan2(-3, 4) = -0.6435 (negative = left).
    assert pilot.heading_error(10.0, 5.0, 0.0, 7.0, 9.0) == pytest.approx(math.atan2(-3, 4))
    assert pilot.heading_error(10.0, 5.0, 0.0, 13.0, 9.0) == pytest.approx(math.atan2(3, 4))
    # Angle pi/2: it faces -x (west), its left is -y (south). (-2, -2) from the origin is 2
    # ahead and 2 to the left: -pi/4.
    assert pilot.heading_error(0.0, 0.0, math.pi / 2, -2.0, -2.0) == pytest.approx(-math.pi / 4)
    # Straight ahead and straight behind.
    assert pilot.heading_error(0.0, 0.0, math.pi / 2, -5.0, 0.0) == pytest.approx(0.0)
    assert abs(pilot.heading_error(0.0, 0.0, 0.0, 0.0, -1.0)) == pytest.approx(math.pi)


def test_controller_steers_left_and_left_turns_the_car_left(pilot):
    """In the real env: a track point on the car's left gives steer < 0, and basic5's left
    (steer -1) turns the hull counter-clockwise, i.e. to the car's left."""
    env, table = pilot.make_env("basic5")
    try:
        env.reset(seed=pilot.PILOT_SEED_BASE)
        hull = env.unwrapped.car.hull
        left_point = hull.GetWorldPoint((-5.0, 10.0))  # local -x: the car's left
        x, y = hull.position
        assert pilot.heading_error(x, y, hull.angle, *left_point) < 0
        d = np.array([left_point[0] - x, left_point[1] - y])
        d /= np.linalg.norm(d)
        line = [(0.0, 0.0, x + 3.5 * k * d[0], y + 3.5 * k * d[1]) for k in range(40)]
        ctl = pilot.Controller(line, pilot.Params(steer_gain=2.5))  # a straight road to the left
        cmd = ctl.command(float(x), float(y), float(hull.angle), 0.0)
        assert cmd[0] == -1.0  # 2.5 * atan2(-5, 10) = -1.16, clipped
        assert pilot.nearest_action(cmd, table) in (2, 3)  # left, or gas (the car is at rest)
        for _ in range(10):
            env.step(3)  # gas
        before = hull.angle
        for _ in range(5):
            env.step(2)  # basic5's left: steer -1
        assert hull.angle > before + 0.1
    finally:
        env.close()


def test_crossed_start(pilot):
    assert pilot.crossed_start(280, 2, 285, 0.96, 0.95)  # over the line with 96 % visited
    assert not pilot.crossed_start(280, 2, 285, 0.94, 0.95)  # too few tiles
    assert not pilot.crossed_start(2, 280, 285, 0.96, 0.95)  # backwards
    assert not pilot.crossed_start(0, 1, 285, 0.0, 0.95)  # the start of the episode


def test_summary_and_conclusion_by_hand(pilot):
    def rows(name, rets, laps):
        return [
            {"set": name, "seed": i, "return": r, "tiles_fraction": 0.5, "lap_completed": lap,
             "frames": 800 if lap else 1000, "lap_95": lap, "lap_95_frames": 790 if lap else None}
            for i, (r, lap) in enumerate(zip(rets, laps, strict=True))
        ]  # fmt: skip

    data = (
        rows("discrete", [500.0, 600.0], [False, False])
        + rows("basic5", [900.0, 910.0], [True, True])
        + rows("smooth7", [880.0, 905.0], [True, False])
        + rows("grid9", [100.0, 200.0], [False, False])
    )
    s = pilot.summarize(data, reps=500)
    assert s["basic5"]["mean_return"] == 905.0
    assert s["basic5"]["laps_completed_text"] == "2/2" and s["smooth7"]["laps_95"] == 1
    assert s["smooth7"]["mean_frames_to_finish"] == 800.0
    assert s["smooth7"]["mean_frames_to_lap_95"] == 790.0
    assert s["grid9"]["mean_frames_to_finish"] is None
    assert s["basic5"]["ci95"] == [900.0, 910.0]  # resamples of 2 tracks: 900, 905 or 910
    assert "paired_diff_from_best" not in s["basic5"]
    # basic5 minus smooth7 per track: 20 and 5; resampled means 5, 12.5 or 20
    assert s["smooth7"]["paired_diff_from_best"] == {
        "best": "basic5", "tracks": 2, "mean": 12.5, "ci95": [5.0, 20.0]
    }  # fmt: skip
    assert s["discrete"]["paired_diff_from_best"]["mean"] == 355.0  # 400 and 310
    line = pilot.conclusion(s)
    assert "highest through basic5 (mean 905.0" in line
    assert "overlaps smooth7" in line  # [880, 905] meets [900, 910]
    assert "lies above the CI of discrete, grid9" in line
    assert "smooth7 +12.5 [+5.0, +20.0]" in line
    assert "(above 0 for discrete, smooth7, grid9)" in line


def test_short_run_writes_the_json(pilot, tmp_path):
    out = tmp_path / "pilot.json"
    res = pilot.main(["--tracks", "1", "--no-tune", "--max-decisions", "30", "--out", str(out)])
    data = json.loads(out.read_text())
    assert data == json.loads(json.dumps(res))
    assert set(data) == {"description", "settings", "rows", "summary", "conclusion"}
    assert data["settings"]["pilot_seeds"] == [3_000_000_000]
    assert data["settings"]["env"]["action_repeat"] == 4
    shared, per_set = data["rows"]["shared"], data["rows"]["per_set"]
    assert [r["set"] for r in shared] == list(pilot.CANDIDATES)
    assert [r["set"] for r in per_set] == [*pilot.CANDIDATES, pilot.REFERENCE]
    for r in shared + per_set:
        assert r["decisions"] == 30 and r["frames"] == 120
        assert not r["lap_completed"] and not r["lap_95"] and r["lap_95_frames"] is None
        assert 0 < r["tiles_fraction"] < 1 and sum(r["action_counts"]) == 30
    assert data["settings"]["episodes_run"] == 5  # untuned: per_set repeats shared (cached)
    for block in ("shared", "per_set"):
        for s in data["summary"][block].values():
            assert s["ci95"][0] <= s["mean_return"] <= s["ci95"][1]
            assert s["laps_completed_text"] == "0/1"
    assert data["conclusion"].startswith("On 1 pilot track the scripted controller")


def test_tune_picks_from_the_grid(pilot):
    run = pilot.Pilot(max_decisions=3)
    try:
        shared, per_set, trials = pilot.tune(
            run, [pilot.TUNING_SEED_BASE], {"steer_gain": (1.0, 2.0)}
        )
    finally:
        run.close()
    assert [t["params"] for t in trials] == [{"steer_gain": 1.0}, {"steer_gain": 2.0}]
    assert shared.steer_gain in (1.0, 2.0) and set(per_set) == {*pilot.CANDIDATES, pilot.REFERENCE}
    best = max(trials, key=lambda t: t["candidate_mean"])
    assert shared.steer_gain == best["params"]["steer_gain"]


def test_candidates_and_grid_options(pilot, tmp_path):
    out = tmp_path / "pilot.json"
    res = pilot.main(["--tracks", "1", "--tuning-tracks", "1", "--max-decisions", "3",
                      "--candidates", "smooth7", "race8", "--grid", "v_max=80,120",
                      "steer_gain=1.5", "steer_weight=1", "--out", str(out)])  # fmt: skip
    assert list(res["settings"]["candidates"]) == ["smooth7", "race8"]
    assert res["settings"]["candidates"]["race8"][1] == [0, 1, 0]  # full gas
    grid = res["settings"]["tuning"]["grid"]
    assert grid["v_max"] == (80.0, 120.0) and grid["steer_gain"] == (1.5,)
    assert [t["params"]["v_max"] for t in res["settings"]["tuning"]["trials"]] == [80.0, 120.0]
    assert [r["set"] for r in res["rows"]["shared"]] == ["smooth7", "race8"]
    assert set(res["summary"]["per_set"]) == {"smooth7", "race8", pilot.REFERENCE}


@pytest.mark.parametrize(
    "args, message",
    [(["--candidates", "fast3"], "unknown set 'fast3'"),
     (["--grid", "speed=1,2"], "KEY one of"),
     (["--grid", "v_max=fast"], "must be numbers")],
)  # fmt: skip
def test_bad_options_name_the_value(pilot, args, message, capsys):
    with pytest.raises(SystemExit):
        pilot.main(args)
    assert message in capsys.readouterr().err
