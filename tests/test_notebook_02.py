"""Notebook 02 (RobotNav) runs with tiny budgets; robotnav_eval on hand-checked cases."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from dqnlib.robotnav_eval import evaluate_rates, outcome, summarize

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK = ROOT / "notebooks" / "02_robotnav_dqn.ipynb"

FORWARD = 0  # DEFAULT_ACTIONS[0]: straight ahead at 1 m/s


def test_forward_into_wall_always_collides():
    # Facing the left wall (x = 0) from x = 1: 0.75 m to contact at 0.1 m per step.
    opts = {"start": (1.0, 5.0, math.pi), "goal": (8.0, 5.0)}
    ev = evaluate_rates(lambda obs: FORWARD, {"name": "robotnav"}, seeds=range(5), options=opts)
    assert ev["outcomes"] == ["collision"] * 5
    assert ev["collision_rate"] == 1.0 and ev["success_rate"] == 0.0
    assert ev["lengths"] == [8] * 5
    assert ev["n"] == 5 and ev["seeds"] == [0, 1, 2, 3, 4]


def test_forward_towards_goal_in_empty_scenario_succeeds():
    # Start (2, 5) facing +x, goal (7, 5): the centre enters the 0.4 m goal disc after 4.6 m.
    opts = {"start": (2.0, 5.0, 0.0), "goal": (7.0, 5.0)}
    ev = evaluate_rates(lambda obs: FORWARD, {"name": "robotnav"}, seeds=[0, 1], options=opts)
    assert ev["outcomes"] == ["success", "success"]
    assert ev["success_rate"] == 1.0
    assert ev["lengths"] == [47, 47]
    assert ev["returns"][0] == pytest.approx(
        100.0 - 0.01 * sum(5.0 - 0.1 * k for k in range(1, 47))
    )


def test_turning_in_circles_times_out():
    # Forward-left forever: a 0.67 m circle in open space never reaches the goal or a wall.
    opts = {"start": (5.0, 5.0, 0.0), "goal": (9.0, 9.0)}
    ev = evaluate_rates(lambda obs: 1, {"name": "robotnav"}, seeds=[0], options=opts)
    assert ev["outcomes"] == ["timeout"] and ev["timeout_rate"] == 1.0
    assert ev["lengths"] == [500]


def test_random_pairs_follow_seeds_and_rates_sum_to_one():
    cfg = {"name": "robotnav", "scenario": "obstacles", "random_start_goal": True}
    a = evaluate_rates(lambda obs: FORWARD, cfg, seeds=[3, 4, 5])
    b = evaluate_rates(lambda obs: FORWARD, cfg, seeds=[3, 4, 5])
    assert a["starts"] == b["starts"] and a["goals"] == b["goals"]
    assert len(set(map(tuple, a["starts"]))) == 3
    assert a["success_rate"] + a["collision_rate"] + a["timeout_rate"] == pytest.approx(1.0)


def test_outcome_and_summarize():
    assert outcome({"is_success": True, "collision": False}, True, False) == "success"
    with pytest.raises(ValueError):
        outcome({"is_success": False, "collision": False}, True, False)
    s = summarize(["collision", "collision", "success", "timeout"], [0, 0, 0, 0], [1, 2, 3, 6])
    assert (s["success_rate"], s["collision_rate"], s["timeout_rate"]) == (0.25, 0.5, 0.25)
    assert s["mean_steps"] == 3.0


def test_notebook_runs_with_tiny_budgets(tmp_path):
    pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    from dqnlib.notebook import execute_notebook

    results = ROOT / "results" / "robotnav"
    before = {p: p.stat().st_mtime_ns for p in results.rglob("*") if p.is_file()}
    overrides = {
        "TRAIN": True,
        "STEPS": {"empty_pose": 300, "obstacles_pose": 300, "obstacles_map": 300},
        "TRAIN_SET": {"learning_starts": 100, "batch_size": 32, "eps_decay_steps": 200},
        "N_EVAL": 3,
        "N_TRAJ": 2,
        "SCRATCH_DIR": str(tmp_path / "runs"),
        "FIG_DIR": str(tmp_path / "figures"),
        "GIF_STRIDE": 10,
    }
    nb = execute_notebook(NOTEBOOK, overrides=overrides, timeout=300)
    errors = [
        o
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.get("outputs", [])
        if o.get("output_type") == "error"
    ]
    assert not errors
    figs = sorted(p.name for p in (tmp_path / "figures").iterdir())
    assert "robotnav_episode.gif" in figs and "robotnav_trajectories.png" in figs
    assert all(name.startswith("robotnav_") for name in figs)
    for name in ("empty_pose", "obstacles_pose", "obstacles_map"):
        assert (tmp_path / "runs" / name / "eval.json").exists()
    after = {p: p.stat().st_mtime_ns for p in results.rglob("*") if p.is_file()}
    assert after == before, "the notebook in TRAIN mode must not touch results/"
