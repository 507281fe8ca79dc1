"""Notebook 01 (CarRacing) runs top to bottom: a tiny training run, evaluation and GIF in tmp_path.

Runs every cell with a training budget of 150 agent steps (one method, one mode), a 1+1 track
evaluation cut at 100 frames and a 5-decision GIF, so a broken cell fails CI in well under 2 min.
"""

from __future__ import annotations

import json
from pathlib import Path

from dqnlib.notebook import execute_notebook

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK = ROOT / "notebooks" / "01_carracing_dqn.ipynb"


def test_notebook_01_executes_with_tiny_budget(tmp_path):
    runs, figs = tmp_path / "runs", tmp_path / "figs"
    overrides = {
        "TRAIN": True,
        "TRAIN_STEPS": 150,
        "TRAIN_METHODS": ["double_dueling"],
        "TRAIN_MODES": ["continuous"],
        "ACTION_SET": "smooth7",
        "TRAIN_OVERRIDES": {
            "learning_starts": 32,
            "batch_size": 32,
            "buffer_size": 500,
            "target_update": 50,
            "eps_decay_steps": 100,
            "hidden": [32],
        },
        # 200-frame episodes: 50 decisions each, so 150 steps log a few episodes.
        "TRAIN_ENV": {"early_stop_patience": 25, "max_episode_steps": 200},
        "TRAIN_PROGRESS": False,
        "RUNS_DIR": str(runs),
        "EVAL": True,
        "EVAL_TRACKS": 1,
        "EVAL_MAX_FRAMES": 100,
        "GIF_STEPS": 5,
        "FIG_DIR": str(figs),
        "CAMPAIGN_ONLY": ["double_dueling-continuous-s0"],
        "CAMPAIGN_TRAIN_STEPS": 40,
        "CAMPAIGN_DQN": {"learning_starts": 32, "buffer_size": 500, "hidden": [32]},
        "CAMPAIGN_ENV": {"max_episode_steps": 100},
    }
    nb = execute_notebook(NOTEBOOK, overrides, timeout=300)

    run = runs / "double_dueling_continuous"
    assert (run / "episodes.csv").is_file() and (run / "model.pt").is_file()
    ev = json.loads((run / "eval.json").read_text())
    assert len(ev["static"]["returns"]) == 1 and len(ev["randomized"]["returns"]) == 1
    assert all(n <= 25 for n in ev["static"]["lengths"] + ev["randomized"]["lengths"])
    for name in (
        "carracing_observation.png",
        "carracing_network.png",
        "carracing_epsilon.png",
        "carracing_learning_curves.png",
        "carracing_eval.png",
        "carracing_best_agent.gif",
    ):
        assert (figs / name).stat().st_size > 0, name
    crun = runs / "campaign" / "part1" / "double_dueling-continuous-s0"
    meta = json.loads((crun / "config.json").read_text())
    assert meta["completed"] and meta["steps_done"] == 40
    assert (crun / "validation.csv").is_file() and (crun / "eval_2.json").is_file()
    assert (figs / "carracing_campaign_curves.png").stat().st_size > 0
    errors = [o for c in nb.cells for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors


def test_notebook_01_is_parameterised_and_has_no_machine_paths():
    text = NOTEBOOK.read_text()
    nb = json.loads(text)
    tagged = [c for c in nb["cells"] if "parameters" in c["metadata"].get("tags", [])]
    assert len(tagged) == 1
    src = "".join(tagged[0]["source"])
    for name in ("TRAIN = False", "EVAL = False", "RUNS_DIR", "FIG_DIR", "GIF_STEPS"):
        assert name in src, name
    for bad in ("/work", "/tmp", "/root", "/home/"):
        assert bad not in text, f"machine path {bad!r} in the committed notebook"
