"""The state of a campaign's runs (done, running, left) read from their dirs, and the summary
table of them: a run's state is what its files and lock say, never a record of its own."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..runs import load_json, run_dir_is_locked, stale_evaluation
from .model import Campaign, RunSpec
from .study import _meta_differences

SKIP_STATES = ("done", "running", "elsewhere", "mismatch", "blocked")
"""States the runner leaves alone: finished, locked by another process, another campaign's, or
closed in the spec without a stopped run to evaluate."""


def select_runs(campaign: Campaign, only: list[str] | None = None) -> list[RunSpec]:
    """The campaign's runs, or those named in ``only`` (an unknown name is an error)."""
    runs = campaign.runs
    if only:
        unknown = sorted(set(only) - {r.name for r in runs})
        if unknown:
            raise ValueError(f"unknown runs {unknown}; the campaign has {[r.name for r in runs]}")
        runs = [r for r in runs if r.name in only]
    return runs


def run_state(campaign: Campaign, run: RunSpec) -> tuple[str, str]:
    """('done' | 'evaluate' | 'running' | 'resume' | 'new' | 'blocked', detail) for one run
    (blocked: closed in the spec with no stopped run to evaluate); a baseline
    run another campaign trains is 'done', 'running', 'elsewhere' (that campaign has it to do)
    or 'mismatch' (its config.json differs from this spec)."""
    if not campaign.trains(run):
        return _baseline_state(campaign, run)
    return _own_state(campaign, run)


def _baseline_state(campaign: Campaign, run: RunSpec) -> tuple[str, str]:
    d = campaign.run_dir(run)
    state, detail = _own_state(campaign, run)
    if state != "new" and (d / "config.json").exists():
        try:
            diff = _meta_differences(run, load_json(d / "config.json"))
        except (OSError, ValueError):
            diff = {}
        if diff:
            return "mismatch", f"{d} differs from the spec in {diff}"
    where = f"in {campaign.baseline}"
    if state in ("done", "running"):
        return state, f"{detail} ({where})"
    detail = f"{state}: {detail}" if detail else state
    return "elsewhere", f"campaign {campaign.baseline} trains it ({detail})"


def _own_state(campaign: Campaign, run: RunSpec) -> tuple[str, str]:
    d = campaign.run_dir(run)
    cfg_path = d / "config.json"
    blocked = f"listed in [closed] ({campaign.closed.get(run.name)}) but "
    if not cfg_path.exists():
        if run.name in campaign.closed:
            return "blocked", blocked + f"{d} holds no run"
        return "new", ""
    if run_dir_is_locked(d):
        last = last_logged(d) or {}
        at = f": {int(last['steps']):,} of {run.steps:,} steps logged" if "steps" in last else ""
        return "running", f"another process holds its lock{at}"
    try:
        meta = load_json(cfg_path)
    except (OSError, ValueError):
        return "resume", "config.json unreadable"
    steps = meta.get("steps_done")
    finished = meta.get("completed") and (steps or 0) >= run.steps
    closed = run.name in campaign.closed and steps is not None
    if finished or closed:
        why = campaign.closed.get(run.name)
        at = f"{steps} steps" if finished else f"closed at {steps:,} of {run.steps:,} steps: {why}"
        missing = [f for f in campaign.eval_files() if not (d / f).exists()]
        if missing:
            return "evaluate", f"{at}; missing {', '.join(missing)}"
        stale = [why for f in campaign.eval_files() if (why := stale_evaluation(d, f))]
        if stale:  # evaluated another policy than model.pt holds now
            return "evaluate", f"{at}; stale: {'; '.join(stale)}"
        return "done", at
    if run.name in campaign.closed:
        return "blocked", blocked + "its config.json has no steps_done (not stopped cleanly)"
    return "resume", f"stopped at step {steps} ({meta.get('stop_reason', 'killed')})"


def summary(campaign: Campaign, only: list[str] | None = None) -> str:
    """A table of the runs (or those named in ``only``) and their state, a count per state,
    and the frames they have left to train, timed at the rate of all the campaign's done runs."""
    picked = {r.name for r in select_runs(campaign, only)}
    states = {r.name: run_state(campaign, r) for r in campaign.runs}
    runs = [r for r in campaign.runs if r.name in picked]
    rows = [(r.name, *states[r.name]) for r in runs]
    width = max(len(r[0]) for r in rows)
    of = f" of {len(campaign.runs)}" if len(runs) < len(campaign.runs) else ""
    noun = "run" if len(campaign.runs) == 1 else "runs"
    lines = [f"campaign {campaign.name}: {len(rows)}{of} {noun} under {campaign.root}"]
    lines += [f"  {n:<{width}}  {s:<8}  {d}" for n, s, d in rows]
    counts: dict[str, int] = {}
    for _, s, _ in rows:
        counts[s] = counts.get(s, 0) + 1
    lines.append("  " + ", ".join(f"{k}: {v}" for k, v in sorted(counts.items())))
    done = [r for r in campaign.runs if states[r.name][0] == "done"]
    totals = compute_totals(campaign, done)
    if totals["runs"]:
        lines.append(
            f"  done runs: {totals['runs']}, {totals['frames']:,} env frames, "
            f"{totals['wall_s'] / 3600:.2f} h of training (validation included, test "
            f"evaluation not): {totals['frames'] / max(totals['wall_s'], 1e-9):.0f} env frames/s"
        )
    left = frames_left(campaign, [r for r, row in zip(runs, rows, strict=True)
                                  if row[1] in ("new", "resume", "running")])  # fmt: skip
    # The rate of the campaign's own done runs where it has any: a study's reused baseline
    # runs may have been trained by older, slower code.
    own = compute_totals(campaign, [r for r in done if campaign.trains(r)])
    basis, which = (own, "the rate of its own done runs") if own["runs"] else (totals, "that rate")
    if left and basis["wall_s"] > 0:
        rate = basis["frames"] / basis["wall_s"]
        lines.append(
            f"  left to train: {left:,} env frames, ~{left / rate / 3600:.1f} h at {which} "
            "on one worker (test evaluations not included)"
        )
    return "\n".join(lines)


def frames_left(campaign: Campaign, runs: list[RunSpec]) -> int:
    """Env frames still to train for ``runs``: each run's budget (agent steps x its action
    repeat) less what it has done, the larger of config.json's ``frames_done`` (written at a
    stop) and episodes.csv's last 'frames' (a run training now); 0 done for a new run."""
    left = 0
    for r in runs:
        budget = r.steps * int(r.env.get("action_repeat", 1))
        d, done = campaign.run_dir(r), 0
        try:
            done = int(load_json(d / "config.json").get("frames_done") or 0)
        except (OSError, ValueError):
            pass
        last = last_logged(d) or {}
        done = max(done, int(last.get("frames", 0)))
        left += max(budget - done, 0)
    return left


def last_logged(run_dir: Path) -> dict[str, float] | None:
    """The last row of a run's episodes.csv as numbers (read from the file's end: a long log),
    or None (no row yet, or unreadable)."""
    path = Path(run_dir) / "episodes.csv"
    try:
        with open(path, "rb") as f:
            header = f.readline().decode().strip().split(",")
            f.seek(max(f.seek(0, 2) - 4096, 0))
            lines = f.read().decode(errors="replace").strip().splitlines()
        row = dict(zip(header, lines[-1].split(","), strict=True))
        return {k: float(v) for k, v in row.items()}
    except (OSError, ValueError, IndexError):
        return None


def compute_totals(campaign: Campaign, runs: list[RunSpec]) -> dict[str, Any]:
    """Env frames (config.json 'frames_done') and training wall time (episodes.csv's last
    'wall_time', which carries over resumes) summed over ``runs``."""
    frames = wall = n = 0
    for r in runs:
        d = campaign.run_dir(r)
        last = last_logged(d)
        try:
            meta = load_json(d / "config.json")
            frames += int(meta.get("frames_done") or last["frames"])
            wall += last["wall_time"]
            n += 1
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return {"runs": n, "frames": frames, "wall_s": wall}
