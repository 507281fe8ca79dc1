"""experiments/failure_analysis.py: the failure classes, from hand-made per-decision traces."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fa():
    spec = importlib.util.spec_from_file_location(
        "failure_analysis", ROOT / "experiments" / "failure_analysis.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    yield mod
    sys.modules.pop(spec.name, None)


def road(n, speed, step=2.0, omega=0.0):
    """``n`` decisions on the road at ``speed``, facing along the track, ``step`` track points
    forwards per decision (progress 0, 2, 4, ... for step 2)."""
    return {
        "speed": np.full(n, float(speed)),
        "omega": np.full(n, float(omega)),
        "heading": np.zeros(n),
        "grass": np.zeros(n, bool),
        "progress": step * np.arange(n),
    }


def test_spin_out_at_speed_then_stopped_on_the_grass(fa):
    tr = road(60, 90)
    tr["omega"][20:24] = 5.0  # a hard rotation in the bend
    tr["heading"][20:] = [30, 60, 100, *[150] * 37]  # points across the track from 22 on
    tr["grass"][22:] = True  # off the road from 22 to the end
    tr["speed"][24:26] = [30, 10]
    tr["speed"][26:] = 0.0  # 34 decisions standing still
    tr["progress"][20:] = 40.0
    c = fa.classify(tr, ended_early=False)
    # the first of the grass run (22) and of the reversed heading (22) coincide; entry speed
    # over decisions 18..22 is 90, |omega| 5 over 18..30, heading 150 over 22..30: a spin-out
    assert (c["onset"], c["trigger"], c["outcome"]) == (22, "spin-out", "stopped")
    assert (c["excursions"], c["recovered_after"], c["decisions_lost"]) == (1, None, 38)
    assert (c["entry_speed"], c["peak_omega"], c["peak_heading_deg"]) == (90.0, 5.0, 150.0)
    assert c["longest_stop"] == 34 and c["grass_share"] == 1.0


def test_going_straight_on_where_the_road_turns_and_off_the_playfield(fa):
    tr = road(30, 60)
    tr["grass"][10:] = True
    tr["heading"][10:] = 70.0  # the road turned 70 degrees; the car did not
    tr["progress"][10:] = 20.0
    c = fa.classify(tr, ended_early=True, max_len=250)
    assert (c["onset"], c["trigger"], c["outcome"]) == (10, "missed the bend", "left the playfield")
    assert c["decisions_lost"] == 240  # to the time limit
    assert c["turning_before"] == 0.0


def test_running_wide_then_rejoining_the_road_the_wrong_way(fa):
    tr = road(50, 80, omega=1.0)
    tr["grass"][10:19] = True  # 9 decisions on grass
    tr["heading"][10:19] = 60.0  # never past 90 within 8 decisions of the onset: no spin
    tr["omega"][10:19] = 3.0
    tr["speed"][10:] = 40.0
    tr["progress"][10:19] = 20.0
    tr["heading"][19:] = 180.0  # back on the road at 19, facing the wrong way
    tr["progress"][19:] = 20.0 - np.arange(1, 32)  # 19 .. -11
    c = fa.classify(tr, ended_early=False)
    # entry speed 80 (decisions 6..9), turning 3 rad/s: ran wide; place back 20 - (-11) = 31
    # track points, 31 decisions on the road facing backwards
    assert (c["onset"], c["trigger"], c["outcome"]) == (10, "ran wide", "drove backwards")
    assert c["excursions"] == 1  # the reversal at 19 is part of the excursion from 10
    assert (c["track_points_back"], c["wrong_way_on_road"]) == (-31.0, 31)


def test_a_short_corner_cut_is_no_excursion_a_longer_one_a_quick_recovery(fa):
    cut = road(40, 50, omega=1.0)
    cut["grass"][10:14] = True  # 4 decisions: fewer than OFF_MIN
    assert fa.classify(cut, ended_early=False)["trigger"] == "none"
    tr = road(40, 50, omega=1.0)
    tr["grass"][10:15] = True
    tr["heading"][10:15] = 20.0
    c = fa.classify(tr, ended_early=False)
    # at 15 the car is on the road, 10 track points past decision 10's place (>= 5)
    assert (c["onset"], c["trigger"], c["outcome"]) == (10, "drove off", "quick recovery")
    assert (c["recovered_after"], c["decisions_lost"]) == (5, 5)


def test_three_short_excursions_are_kept_leaving_the_road(fa):
    tr = road(70, 50, omega=1.0)
    for a in (10, 30, 50):
        tr["grass"][a : a + 5] = True  # each back on course 5 decisions later
    c = fa.classify(tr, ended_early=False)
    # the decisive one (the first of three of 5 lost decisions) lost 5 of 15: under half
    assert (c["excursions"], c["decisions_lost"], c["decisions_lost_all_excursions"]) == (3, 5, 15)
    assert (c["onset"], c["outcome"]) == (10, "kept leaving the road")


def test_cvar_and_the_tail_from_test_files(fa):
    seeds = list(range(20))
    evals = {
        "a": {"returns": [900.0] * 18 + [450.0, 880.0], "seeds": seeds, "lengths": [250] * 20},
        "b": {"returns": [910.0] * 19 + [300.0], "seeds": seeds, "lengths": [250] * 20},
    }
    t = fa.tail_table("tile_skip", evals)
    # 40 episodes: the worst 5 % are 2, (300 + 450) / 2; per run the worst 1 of 20
    assert (t["worst_5pc_episodes"], t["cvar_5pc"], t["catastrophic_episodes"]) == (2, 375.0, 2)
    assert t["per_run"]["a"]["cvar_5pc"] == 450.0 and t["per_run"]["b"]["cvar_5pc"] == 300.0
    assert [(e["run"], e["seed"], e["in_worst_5pc"]) for e in t["tail"]] == [
        ("b", 19, True),
        ("a", 18, True),
    ]
