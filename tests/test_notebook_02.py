"""Notebook 02 (RobotNav) runs with tiny budgets and shows Part II's best runs; robotnav_eval on
hand-checked cases."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest

from dqnlib.robotnav_eval import evaluate_rates, outcome, summarize

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK = ROOT / "notebooks" / "02_robotnav_dqn.ipynb"

FORWARD = 0  # DEFAULT_ACTIONS[0]: straight ahead at 1 m/s
# Words of a lab log, not of a notebook for a newcomer (markdown cells only: code names files).
BANNED = re.compile(r"\b[Ii]ssue \d+|\b[Ss]ession \d+|\blevers?\b|\bsnapshots?\b", re.I)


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


def _snapshot(results: Path) -> tuple[dict[Path, int], set[Path]]:
    """Every file's mtime under ``results``, and the run dirs a campaign is training now (their
    lock held by another process): those change during the test whatever the notebook does."""
    from dqnlib.runs import run_dir_is_locked

    busy = {p.parent for p in results.rglob(".lock") if run_dir_is_locked(p.parent)}
    files = {}
    for p in results.rglob("*"):
        try:
            if p.is_file():
                files[p] = p.stat().st_mtime_ns
        except FileNotFoundError:  # a temporary file of a run in progress
            pass
    return files, busy


def _changes(before, after) -> list[str]:
    """Files added, removed or modified between two snapshots, outside the busy run dirs."""
    (fa, busy_a), (fb, busy_b) = before, after
    busy = busy_a | busy_b
    return sorted(
        str(p)
        for p in set(fa) | set(fb)
        if fa.get(p) != fb.get(p) and not any(d in p.parents for d in busy)
    )


def test_notebook_runs_with_tiny_budgets(tmp_path):
    pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    from dqnlib.campaign import parse_spec
    from dqnlib.notebook import execute_notebook

    results = ROOT / "results" / "robotnav"
    before = _snapshot(results)
    # One PoseOnly run, the main (local map) run of seed 0 and one variant run on top of it.
    only = [
        "40k-double_dueling-empty_pose-s0",
        "double_dueling-obstacles_map-s0",
        "map_net=conv-double_dueling-obstacles_map-s0",
    ]
    overrides = {
        "TRAIN": True,
        "TRAIN_STEPS": 300,
        "TRAIN_DQN": {
            "learning_starts": 100,
            "batch_size": 32,
            "buffer_size": 1_000,
            "eps_decay_steps": 200,
        },
        "TRAIN_PAIRS": 3,
        "TRAIN_ONLY": only,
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
    pngs = (
        "scenarios local_map learning_curves rates trajectories hard_cases hard_cases_final levers"
    )
    for name in pngs.split():
        assert f"robotnav_{name}.png" in figs, name
    assert "robotnav_episode.gif" in figs
    assert all(name.startswith("robotnav_") for name in figs)
    runs = tmp_path / "runs"
    for name in only[:2]:
        assert (runs / "part2" / name / "eval.json").exists()
        assert (runs / "part2" / name / "validation.csv").exists()
    assert (runs / "part2_levers" / only[2] / "eval.json").exists()
    ev = json.loads((runs / "part2" / only[1] / "eval.json").read_text())
    assert ev["n"] == 3 and ev["steps_done"] == 300
    # Only the chosen runs are trained.
    assert sorted(p.name for p in (runs / "part2").iterdir() if p.is_dir()) == sorted(only[:2])
    text = "\n".join(
        o.get("text", "") + str(o.get("data", {}).get("text/markdown", ""))
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.get("outputs", [])
    )
    part2 = parse_spec(ROOT / "experiments" / "part2.toml")
    variants = parse_spec(ROOT / "experiments" / "part2_levers.toml")
    n_variants = sum(variants.trains(r) for r in variants.runs)
    assert f"2 of {len(part2.runs)} headline runs" in text
    assert f"1 of {n_variants} variant runs" in text
    # Part II's best runs (the longer recipe) are read from results/ in TRAIN mode too
    assert "| obstacles, local map | part2_long | 400,000 |" in text
    changed = _changes(before, _snapshot(results))
    assert not changed, f"the notebook in TRAIN mode must not touch results/: {changed}"


def test_committed_notebook_02_shows_the_best_runs():
    """The committed outputs (default mode) show part2, part2_select and part2_long, and the
    video of the best local-map run; the markdown has no lab-log words."""
    nb = json.loads(NOTEBOOK.read_text())
    text = "\n".join(
        "".join(o.get("text", "")) + "".join(o.get("data", {}).get("text/markdown", ""))
        for c in nb["cells"]
        if c["cell_type"] == "code"
        for o in c.get("outputs", [])
    )
    for expected in (
        "headline runs** are trained and tested",
        "| obstacles, local map | part2_long | 400,000 |",
        "| borders only, PoseOnly | validation success (200 pairs) |",
        "the learned policy is below the rule",
        "results/robotnav/part2_long/",
    ):
        assert expected in text, expected
    for c in nb["cells"]:
        if c["cell_type"] == "markdown":
            found = BANNED.search("".join(c["source"]))
            assert not found, f"lab-log word {found.group(0)!r} in a markdown cell"
    assert not [o for c in nb["cells"] for o in c.get("outputs", []) if o["output_type"] == "error"]
