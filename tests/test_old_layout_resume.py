"""A run written by the code before its modules were split into packages (dqnlib/runs.py,
campaign.py, replay.py) resumes exactly on today's code.

The fixture was written by that code (commit bfce903): a CartPole run stopped by
``--max-episodes 12`` at step 227 with its replay saved, and the episode log of the same run
trained without a stop to 600 steps::

    python -m dqnlib train --env CartPole-v1 --method double --set learning_starts=64 \\
        --set batch_size=32 --set buffer_size=1000 --set hidden=[16] --set seed=3 \\
        --checkpoint-every 100 --steps 600 [--max-episodes 12 --save-replay] --run-dir R
"""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

from dqnlib import __main__ as cli

FIXTURES = Path(__file__).parent / "fixtures"


def rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return [{k: v for k, v in r.items() if k != "wall_time"} for r in csv.DictReader(f)]


def test_a_run_of_the_old_layout_resumes_to_the_uninterrupted_log(tmp_path):
    run = tmp_path / "run"
    shutil.copytree(FIXTURES / "old_layout_run", run)
    assert len(rows(run / "episodes.csv")) == 12
    args = ["train", "--run-dir", str(run), "--resume", "--steps", "600", "--no-progress"]
    assert cli.main(args) == 0
    full = rows(FIXTURES / "old_layout_full_episodes.csv")
    assert len(full) == 26
    assert rows(run / "episodes.csv") == full
