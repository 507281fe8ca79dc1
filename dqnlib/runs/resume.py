"""What a run directory holds to resume from, read and checked. Nothing here changes a file,
the learner or the replay: :class:`~dqnlib.runs.training_run.TrainingRun` applies what these
functions return.

A run resumes from checkpoint.pt (exact where it names a saved replay, see
:func:`read_checkpoint`) or, where checkpoint.pt is gone (a fresh clone of a stopped run's
committed files), from model.pt's 'final' weights and the logs (not exact, see
:func:`read_committed`).
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import DQNConfig
from .files import RESTORE, CheckpointError, load_json, read_episodes, read_rows, safe_load
from .replay_state import load_replay_state
from .rundir import is_replay_file

CHECKPOINT_KEYS = ("agent", "step", "frames", "episode", "wall_time", "best_mean", "rng")
"""What a checkpoint.pt must hold to resume from."""


def saved_config(run_dir: Path, meta: dict[str, Any]) -> dict[str, Any]:
    """The run's saved config.json, checked against this run's ``meta`` (its 'dqn' and 'env'
    blocks; a DQNConfig field added since the run was saved compares as its default).

    Raises:
        CheckpointError: no config.json (nothing was saved to resume from).
        ValueError: not a run's config.json, or the config differs.
    """
    config_path = run_dir / "config.json"
    if not config_path.exists():
        raise CheckpointError(
            f"{config_path} does not exist: nothing to resume from (the run was stopped before "
            "it wrote one, or this is not a run dir); start afresh with overwrite=True "
            "(--overwrite)"
        )
    saved = load_json(config_path)
    if not (isinstance(saved, dict) and isinstance(saved.get("dqn"), dict)):
        raise ValueError(f"{config_path}: not a run's config.json (no 'dqn' block)")
    # Compare as JSON sees them: tuples (conv, hidden) come back from config.json as lists.
    now = json.loads(json.dumps({"dqn": meta["dqn"], "env": meta["env"]}))
    defaults = json.loads(json.dumps(DQNConfig().to_dict()))
    saved_dqn = {**defaults, **saved["dqn"]}
    diff = sorted(
        k
        for k in set(saved_dqn) | set(now["dqn"])
        if k != "extra" and saved_dqn.get(k) != now["dqn"].get(k)
    )
    if diff or saved.get("env", {}) != now["env"]:
        raise ValueError(
            f"{run_dir}: config differs from the saved run in {diff or ['env']}; "
            "resume with the same config or start a new run directory"
        )
    return saved


@dataclass
class Checkpoint:
    """A run's checkpoint.pt, loaded and checked, and the replay state it names."""

    path: Path
    state: dict[str, Any]
    """checkpoint.pt's contents (every key of CHECKPOINT_KEYS present)."""
    replay_file: str | None
    """The replay file it names (None: it saved none)."""
    replay_state: dict[str, Any] | None
    """That file's ``state_dict`` (None: none saved, or the file is gone)."""


INEXACT = "--allow-inexact-resume (allow_inexact_resume=True)"
"""How a user allows a resume that refills a replay the checkpoint names but that is lost."""


def read_checkpoint(run_dir: Path, map_location: Any, lost_replay_ok: bool = False) -> Checkpoint:
    """Load ``run_dir/checkpoint.pt`` (its tensors onto ``map_location``) and its replay.
    ``lost_replay_ok``: a replay file the checkpoint names but that is gone is no error (the
    replay then refills: not an exact resume).

    Raises:
        CheckpointError: checkpoint.pt unreadable or incomplete, its replay damaged, or (unless
            ``lost_replay_ok``) missing.
    """
    ckpt_path = run_dir / "checkpoint.pt"
    ck = safe_load(ckpt_path, map_location=map_location)
    missing = [k for k in CHECKPOINT_KEYS if not (isinstance(ck, dict) and k in ck)]
    if missing:
        raise CheckpointError(f"{ckpt_path}: incomplete checkpoint: missing {missing}")
    # The replay file this checkpoint names (older checkpoints: replay.pt).
    replay_file = ck.get("replay_file") or ("replay.pt" if ck.get("replay_saved") else None)
    named = isinstance(replay_file, str) and is_replay_file(replay_file) and "/" not in replay_file
    if replay_file is not None and not named:
        raise CheckpointError(f"{ckpt_path}: replay_file={replay_file!r} is not a replay file")
    replay_state = None
    if replay_file is not None and os.path.lexists(run_dir / replay_file):
        replay_state = load_replay_state(run_dir, replay_file)
    elif replay_file is not None and not lost_replay_ok:
        raise CheckpointError(
            f"{ckpt_path}: its replay {run_dir / replay_file} is missing (deleted?), so the run "
            f"cannot resume exactly; restore the file, or pass {INEXACT} to refill the replay "
            "with the current policy instead"
        )
    return Checkpoint(ckpt_path, ck, replay_file, replay_state)


@dataclass
class Logs:
    """episodes.csv and validation.csv as a resume keeps them: each file's header and the rows
    kept, read and checked (None: no such file). Nothing is written until the caller does."""

    episodes: tuple[list[str], list[dict[str, Any]]] | None
    validation: tuple[list[str], list[dict[str, Any]]] | None


def read_logs(run_dir: Path, episodes: int, step: int, checkpoint: Path | None) -> Logs:
    """The first ``episodes`` rows of episodes.csv and the rows of validation.csv up to
    ``step``, the rows past them being those a resume logs again. ``checkpoint``: the file the
    counters come from; given, the log must hold those episodes whole and in order.

    Raises:
        CheckpointError: the log lacks rows the checkpoint counts (cut short, emptied, edited),
            naming the file and the episodes.
        ValueError: a log that is not a CSV log of this project, naming the file and line.
    """
    ep_path, val_path = run_dir / "episodes.csv", run_dir / "validation.csv"
    header, rows = read_rows(ep_path)
    if checkpoint is not None and episodes > 0:
        _check_episode_rows(ep_path, header, rows, episodes, step, checkpoint)
    kept_episodes = (header, rows[:episodes]) if os.path.lexists(ep_path) else None
    header, rows = read_rows(val_path)
    if rows and "steps" not in header:
        raise ValueError(f"{val_path}: no 'steps' column: not a validation log; {RESTORE}")
    kept = []
    for i, r in enumerate(rows):
        if i == len(rows) - 1 and (None in r.values() or None in r):
            break  # the last row, cut short by a kill while it was written: logged again
        try:
            at = int(r["steps"])
        except (TypeError, ValueError):
            raise ValueError(f"{val_path}, line {i + 2}: steps={r['steps']!r} is not a step "
                             f"count: not a validation log; {RESTORE}") from None  # fmt: skip
        if at <= step:
            kept.append(r)
    return Logs(kept_episodes, (header, kept) if header else None)


def _check_episode_rows(
    path: Path, header: list[str], rows: list[dict], n: int, step: int, checkpoint: Path
) -> None:
    """CheckpointError, naming the episodes, unless the first ``n`` rows are episodes 0 to
    n - 1, each row whole and a row of numbers, the last of them at or before ``step``."""
    bad: tuple[int, str] | None = None
    if not os.path.lexists(path):
        bad = (0, "there is no such file")
    elif rows and not {"episode", "steps"} <= set(header):
        bad = (0, "it has no 'episode' and 'steps' columns")
    for i, r in enumerate(rows[:n] if bad is None else []):
        if None in r.values() or None in r:
            bad = (i, f"line {i + 2} is cut short or has extra fields")
        else:
            try:
                [float(v) for v in r.values() if v != ""]
                ep = float(r["episode"])
            except ValueError:
                bad = (i, f"line {i + 2} is not a row of numbers")
            else:
                bad = (i, f"line {i + 2} holds episode {ep:g}") if ep != i else None
        if bad is not None:
            break
    if bad is None and len(rows) < n:
        bad = (len(rows), f"the log holds {len(rows)} rows")
    if bad is None and float(rows[n - 1]["steps"]) > step:
        bad = (n - 1, f"episode {n - 1} ends at step {rows[n - 1]['steps']}, past the "
               "checkpoint's")  # fmt: skip
    if bad is not None:
        j, what = bad
        which = f"episode {j}" if j == n - 1 else f"episodes {j}-{n - 1}"
        raise CheckpointError(
            f"{path}: the rows of {which} are missing or damaged ({what}), but "
            f"{checkpoint.name} (step {step:,}) counts {n} episodes: resuming would lose them; "
            "restore episodes.csv (e.g. from git) or start afresh with --overwrite"
        )


@dataclass
class CommittedRun:
    """What a stopped run's committed files give to go on from without its checkpoint.pt."""

    model_path: Path
    step: int
    frames: int
    weights: dict[str, Any]
    """model.pt's policies by name ('final' among them; 'best', 'best_train')."""
    episodes: list[dict[str, float]]
    """episodes.csv's rows up to ``step`` (those past it are redone)."""


def read_committed(
    run_dir: Path, saved: dict[str, Any], log: Callable[[str], Any]
) -> CommittedRun | None:
    """The weights, counters and episode rows to continue a run whose checkpoint.pt is gone:
    model.pt's 'final' weights, the counters model.pt's ``final_at`` gives (else config.json's
    ``steps_done``) and episodes.csv's rows up to that step. None where the files do not allow
    it (no model.pt, no 'final' weights, no step to go on from); ``log`` says why where it is
    not plain."""
    steps, frames = saved.get("steps_done"), saved.get("frames_done")
    last = (saved.get("resumes") or [{}])[-1]
    if steps is None and isinstance(last, dict) and last.get("from") == "model.pt":
        # killed after such a resume, before its first checkpoint: model.pt is unchanged
        steps, frames = last.get("step"), last.get("frames")
    model_path = run_dir / "model.pt"
    if not model_path.exists():
        return None
    blob = safe_load(model_path)
    at = blob.get("final_at") if isinstance(blob, dict) else None
    if (isinstance(at, dict) and isinstance(at.get("step"), int)
            and isinstance(at.get("frames"), int)):  # fmt: skip
        # The counters saved with the weights themselves: a run killed mid-way (no
        # steps_done in config.json, its logs run on past the checkpoint) goes back there.
        if steps is not None and steps != at["step"]:
            log(f"{model_path}: its final weights are from step {at['step']}, "
                f"config.json says {steps}: going on from {at['step']}")  # fmt: skip
        steps, frames = at["step"], at["frames"]
    if not (isinstance(steps, int) and steps > 0 and isinstance(frames, int)):
        return None
    weights = (blob.get("weights") if isinstance(blob, dict) else None) or {}
    if "final" not in weights:
        log(f"{model_path}: no 'final' weights to continue from")
        return None
    rows = [r for r in (read_episodes(run_dir) if (run_dir / "episodes.csv").exists()
                        else []) if r["steps"] <= steps]  # fmt: skip
    return CommittedRun(model_path, steps, frames, weights, rows)


def best_rolling_mean(returns: list[float], window: int) -> float | None:
    """The highest mean of ``window`` consecutive returns (None: fewer than ``window``).

    >>> best_rolling_mean([1.0, 3.0, 2.0, 0.0], 2)
    2.5
    >>> best_rolling_mean([1.0], 2) is None
    True
    """
    means = [np.mean(returns[i - window : i]) for i in range(window, len(returns) + 1)]
    return float(max(means)) if means else None


def best_validation(
    path: Path, steps: int, score: Callable[[float, float], float]
) -> tuple[float, int] | None:
    """The best score of validation.csv's rows up to ``steps`` (``score(mean, success)`` of
    each) and the step of the last of them; None without such rows."""
    if not path.exists():
        return None
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if int(r["steps"]) <= steps]
    if not rows:
        return None
    scores = [score(float(r["mean"]), float(r.get("success") or 0)) for r in rows]
    return max(scores), int(rows[-1]["steps"])
