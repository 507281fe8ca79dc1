"""Notebook 01 (CarRacing): it runs top to bottom, and it shows the headline runs.

The executed test trains 150 agent steps (one method, one mode) and a 40-step campaign run into
tmp_path, replays the best agents on 1 + 1 tracks cut at 100 frames and draws a 5-decision GIF,
so a broken cell fails CI in about a minute; the committed sections read results/ as in the
default mode. The other tests read the committed notebook and the GIF's record only.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from dqnlib.notebook import execute_notebook

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK = ROOT / "notebooks" / "01_carracing_dqn.ipynb"
VARIANTS = ROOT / "results" / "carracing" / "part1_900_levers"
BEST_PREFIX = "tile_skip=true-double-continuous-s"
# Words of a lab log, not of a notebook for a newcomer (markdown cells only: code names files).
BANNED = re.compile(r"\b[Ii]ssue \d+|\b[Ss]ession \d+|\blevers?\b|\bsnapshots?\b", re.I)


def best_static_run() -> str:
    """The tile-skip seed with the highest committed 100-track static-colour test mean."""
    runs = []
    for d in sorted(VARIANTS.glob(BEST_PREFIX + "*")):
        meta = json.loads((d / "config.json").read_text())
        ev = d / "eval_200.json"
        if meta.get("completed") and ev.is_file():
            runs.append((json.loads(ev.read_text())["static"]["mean"], -meta["seed"], d.name))
    assert runs, "no committed tile-skip run"
    return max(runs)[2]


def outputs_text(nb) -> str:
    parts = []
    for c in nb["cells"]:
        for o in c.get("outputs", []) if c["cell_type"] == "code" else []:
            text = o.get("text", "")
            md = o.get("data", {}).get("text/markdown", "")
            parts.append("".join(text) if isinstance(text, list) else text)
            parts.append("".join(md) if isinstance(md, list) else md)
    return "\n".join(parts)


def test_notebook_01_executes_with_tiny_budget(tmp_path):
    pytest.importorskip("nbclient")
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
        "TRAIN_CAMPAIGN": True,
        "CAMPAIGN_ONLY": ["double_dueling-continuous-s0"],
        "CAMPAIGN_TRAIN_STEPS": 40,
        "CAMPAIGN_DQN": {"learning_starts": 32, "buffer_size": 500, "hidden": [32]},
        "CAMPAIGN_ENV": {"max_episode_steps": 100},
        "RUNS_DIR": str(runs),
        "EVAL": True,
        "EVAL_TRACKS": 1,
        "EVAL_MAX_FRAMES": 100,
        "GIF_STEPS": 5,
        "FIG_DIR": str(figs),
    }
    nb = execute_notebook(NOTEBOOK, overrides, timeout=300)
    errors = [o for c in nb.cells for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors

    run = runs / "double_dueling_continuous"
    assert (run / "episodes.csv").is_file() and (run / "model.pt").is_file()
    ev = json.loads((run / "eval.json").read_text())
    assert len(ev["static"]["returns"]) == 1 and len(ev["randomized"]["returns"]) == 1
    assert all(n <= 25 for n in ev["static"]["lengths"] + ev["randomized"]["lengths"])
    crun = runs / "campaign" / "part1" / "double_dueling-continuous-s0"
    meta = json.loads((crun / "config.json").read_text())
    assert meta["completed"] and meta["steps_done"] == 40
    assert (crun / "validation.csv").is_file() and (crun / "eval_2.json").is_file()

    for name in (
        "carracing_observation.png",
        "carracing_network.png",
        "carracing_epsilon.png",
        "carracing_campaign_curves.png",
        "carracing_q_estimates.png",
        "carracing_learning_curves.png",
        "carracing_eval.png",
        "carracing_campaign_curves_randomized.png",
        "carracing_900_curves.png",
        "carracing_best_agents.png",
        "carracing_best_agent.gif",
        "carracing_my_learning_curves.png",
        "carracing_my_eval.png",
        "carracing_my_campaign_curves.png",
    ):
        assert (figs / name).stat().st_size > 0, name
    # The GIF shows the best static-colour agent, chosen from the committed data.
    record = json.loads((figs / "carracing_best_agent.json").read_text())
    assert record["run"] == f"results/carracing/part1_900_levers/{best_static_run()}"
    assert record["policy"] == "best" and record["decisions"] == 5
    assert record["whole_episode"] is False

    text = outputs_text(nb)
    assert "highest 100-track mean in discrete mode" in text
    assert (
        f"best static-colour agent: results/carracing/part1_900_levers/{best_static_run()}" in text
    )
    assert "ddqn_discrete_randomized" not in text
    # the TD-target and dueling-head examples ran (their asserts are in the cells)
    assert "DQN target y        : [5.5, -1.0]" in text
    assert "Q(s, .) = [8.0, 9.0, 13.0]" in text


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


def test_committed_notebook_01_shows_the_headline_runs():
    """The committed outputs (default mode) show the comparison, the randomized retraining, the
    best agents and the method's code; not the abandoned single run; no lab-log words."""
    nb = json.loads(NOTEBOOK.read_text())
    text = outputs_text(nb)
    source = "\n".join("".join(c["source"]) for c in nb["cells"])
    assert "ddqn_discrete_randomized" not in text + source
    for expected in (
        "part1: 27 of 27 runs trained and tested",
        "highest 100-track mean in discrete mode",
        "highest 100-track mean in continuous mode",
        "DQN's bias minus Double DQN's",
        "retrained with random colours: dueling discrete",
        f"best static-colour agent: results/carracing/part1_900_levers/{best_static_run()}",
        "best random-colour agent: results/carracing/part1_900_rgb/",
        "def td_target(",
        "class DuelingHead(",
    ):
        assert expected in text, expected
    for c in nb["cells"]:
        if c["cell_type"] == "markdown":
            found = BANNED.search("".join(c["source"]))
            assert not found, f"lab-log word {found.group(0)!r} in a markdown cell"
    errors = [o for c in nb["cells"] for o in c.get("outputs", []) if o["output_type"] == "error"]
    assert not errors


def test_committed_gif_shows_the_best_static_agent():
    figs = ROOT / "report" / "figures"
    record = json.loads((figs / "carracing_best_agent.json").read_text())
    best = best_static_run()
    assert record["run"] == f"results/carracing/part1_900_levers/{best}"
    ev = json.loads((VARIANTS / best / "eval_200.json").read_text())
    assert record["track_seed"] == ev["static"]["seeds"][0]
    assert record["committed_return"] == round(ev["static"]["returns"][0], 1)
    # the whole episode, replayed: the same return as the committed test of that track
    assert record["whole_episode"] and record["return"] == record["committed_return"]
    gif = figs / record["gif"]
    assert 0 < gif.stat().st_size < 5_000_000
