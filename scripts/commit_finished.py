"""Commit each finished run of a campaign as soon as it is done (run it in a loop beside one).

For every run of the specs whose state is 'done' (trained to its budget and evaluated) and whose
files are not committed yet: keep only the reported policy in a model.pt of more than 1 MB
(``--keep``, default 'best'; checkpoint.pt, never committed, still holds the final weights for
a later resume; a small model.pt, e.g. a robot's MLP, keeps both of its policies),
then ``git commit`` exactly that run's small files (config.json, episodes.csv, validation.csv,
model.pt, eval*.json) and the campaign's frozen spec (which the report reads for the planned
seeds) with the README results table and report rebuilt from the committed runs
(``report/build_report.py --committed``) in one commit, nothing else of the work tree.

    python scripts/commit_finished.py experiments/part1_matrix.toml            # once
    python scripts/commit_finished.py experiments/part1_matrix.toml --every 120  # loop
    python scripts/commit_finished.py experiments/part1_matrix.toml experiments/part2.toml \
        --every 120  # several specs
    python scripts/commit_finished.py experiments/part1_matrix.toml --partial  # session end
    python scripts/commit_finished.py experiments/part1_study.toml \
        --drop-weights 'part1_study/*-s1'  # these runs commit without model.pt

``--drop-weights PATTERN`` (repeatable; fnmatch on ``<campaign>/<run name>``): a matching finished
run is committed without its policy weights, to keep ``results/`` small: model.pt is deleted and
``model_removed.json`` records its size, its sha256 and the policies it held, so the run's
evaluation files (measured on those weights before removal) say what they were measured on. Use
it only where the weights are not a deliverable (e.g. a hyperparameter study's extra seeds).

``--partial`` (once, at a session's end, after the campaign workers were stopped with SIGINT,
which writes their checkpoints): commits every stopped run (state 'resume': config.json says
``completed: false`` with its ``steps_done``) as it stands at its checkpoint, labelled by that
config.json, with episodes.csv and validation.csv cut to the rows at or before ``steps_done``
(a row logged after the checkpoint would be logged again on resume), and model.pt keeping its
'final' policy besides ``--keep``. The checkpoint and the replay stay local and uncommitted; a
later ``campaign`` call resumes the run exactly from them, or, in a fresh clone that lacks
them, continues it from the committed files (model.pt's 'final' weights; not exact, recorded
in config.json's ``resumes``; dqnlib.runs). The finished run replaces these files in its own
commit.
"""

from __future__ import annotations

import argparse
import fnmatch
import hashlib
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dqnlib.campaign import parse_spec, run_state  # noqa: E402
from dqnlib.runs import atomic_torch_save, safe_load, truncate_rows  # noqa: E402

FILES = ("config.json", "episodes.csv", "validation.csv", "model.pt")
SLIM_ABOVE = 1_000_000
"""Bytes: a model.pt larger than this keeps only the ``--keep`` policies."""


def slim_model(path: Path, keep: list[str]) -> None:
    if path.stat().st_size <= SLIM_ABOVE:
        return
    blob = safe_load(path)
    if set(blob["weights"]) <= set(keep):
        return
    blob["weights"] = {k: v for k, v in blob["weights"].items() if k in keep}
    atomic_torch_save(blob, path)


REMOVED = "model_removed.json"


def drop_weights(run_dir: Path, why: str) -> Path:
    """Delete ``run_dir/model.pt``, first writing ``model_removed.json``: its bytes, sha256 and
    policies, and ``why``. Returns that file. A run whose model.pt is gone already keeps the
    record it has (a second call changes nothing)."""
    record, model = run_dir / REMOVED, run_dir / "model.pt"
    if not model.exists():
        if record.exists():
            return record
        raise FileNotFoundError(f"{model}: no model.pt to remove and no {REMOVED} either")
    data = model.read_bytes()
    info = {
        "file": "model.pt",
        "bytes": len(data),
        "sha256": hashlib.sha256(data).hexdigest(),
        "policies": sorted(safe_load(model)["weights"]),
        "why": why,
    }
    tmp = record.with_name(f".{REMOVED}.tmp")
    tmp.write_text(json.dumps(info, indent=2) + "\n")
    tmp.replace(record)
    model.unlink()
    return record


DROP_WHY = (
    "not committed, to keep results/ small (a study's extra seed: its numbers are in the "
    "eval*.json files, measured on these weights before they were removed)"
)


def kept_policies(keep: list[str], partial: bool) -> list[str]:
    """The policies a committed model.pt keeps: ``keep``, and for a stopped run 'final' too (a
    fresh clone continues it from those weights; dqnlib.runs)."""
    return [*keep, "final"] if partial and "final" not in keep else list(keep)


def cut_logs(run_dir: Path, steps_done: int) -> list[str]:
    """Drop the rows of episodes.csv and validation.csv whose 'steps' is above ``steps_done``
    (dqnlib.runs.truncate_rows, as a resume does); returns the names of the files that changed."""
    changed = []
    for name in ("episodes.csv", "validation.csv"):
        path = run_dir / name
        if not path.exists():
            continue
        before = path.read_bytes()
        truncate_rows(path, lambda r: int(r["steps"]) <= steps_done)
        if path.read_bytes() != before:
            changed.append(name)
    return changed


def git(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)


def once(
    spec: str, keep: list[str], partial: bool = False, drop: tuple[str, ...] = ()
) -> list[str]:
    """Commit every finished, uncommitted run (``partial``: every stopped one, at its
    checkpoint) with the README table and report rebuilt from the committed runs, all in ONE
    commit: a stop between two commits could otherwise leave a committed run with a stale
    README table (which a test checks)."""
    from dqnlib.runs import load_json

    campaign = parse_spec(ROOT / spec, results=ROOT / "results")
    done, rel, labels = [], [], []
    for run in campaign.runs:
        state = run_state(campaign, run)[0]
        if not campaign.trains(run) or state != ("resume" if partial else "done"):
            continue  # a study's baseline run is its own campaign's to commit
        d = campaign.run_dir(run)
        if partial:
            try:
                meta = load_json(d / "config.json")
            except (OSError, ValueError):
                continue  # killed before its first config.json: nothing to show
            steps = meta.get("steps_done")
            if meta.get("completed") or not isinstance(steps, int) or not (d / "model.pt").exists():
                continue
            cut_logs(d, steps)
            label = f"{run.name} at {steps:,} of {run.steps:,} steps ({meta.get('stop_reason')})"
        dropped = not partial and any(
            fnmatch.fnmatchcase(f"{campaign.name}/{run.name}", pat) for pat in drop
        )
        names = FILES + (REMOVED,) if dropped else FILES
        paths = [d / f for f in names if (d / f).exists()] + sorted(d.glob("eval*.json"))
        files = [str(p.relative_to(ROOT)) for p in paths]
        if not git("status", "--porcelain", "--", *files).stdout.strip():
            continue  # committed already
        if dropped:
            files.append(str(drop_weights(d, DROP_WHY).relative_to(ROOT)))
            # model.pt stays in the list only where git tracks it (its deletion is committed)
            files = [f for f in files if (ROOT / f).exists() or git("ls-files", "--", f).stdout]
        else:
            slim_model(d / "model.pt", kept_policies(keep, partial))
        done.append(run.name)
        labels.append(label if partial else run.name)
        rel += files
    if not done:
        return []
    for frozen in sorted(campaign.root.glob("spec.*")):  # the report counts planned seeds in it
        rel.append(str(frozen.relative_to(ROOT)))
    # staged runs (a removed model.pt: its deletion) count as committed for build_report --committed
    git("add", "-A", "--", *rel)
    r = subprocess.run([sys.executable, "report/build_report.py", "--committed"], cwd=ROOT,
                       capture_output=True, text=True)  # fmt: skip
    if r.returncode != 0:
        git("reset", "-q", "--", *rel)
        print(f"report rebuild failed, nothing committed: {r.stderr.strip()[-500:]}",
              file=sys.stderr)  # fmt: skip
        return []
    report = ["README.md", "report/data.json", "report/report.pdf"]
    report += [str(p.relative_to(ROOT)) for p in sorted((ROOT / "report/figures").glob("report_*"))]
    report = [p for p in report if git("status", "--porcelain", "--", p).stdout.strip()]
    if partial:
        msg = (f"results: {campaign.name} runs stopped before their budget, committed at their "
               f"checkpoints and labelled so: {'; '.join(labels)}; logs cut to the checkpoint "
               "step and model.pt keeping its final weights; checkpoint and replay stay local "
               "for an exact resume")  # fmt: skip
    else:
        closed = [n for n in done if n in campaign.closed]
        msg = (
            f"results: {campaign.name}/{', '.join(done)} ("
            + ("completed)" if not closed else f"closed before the budget: {', '.join(closed)})")
            + ", README table and report"
        )
    for _ in range(10):  # another developer's commit may hold the index lock
        git("add", "-A", "--", *rel, *report)
        if git("commit", "-m", msg, "--", *rel, *report).returncode == 0:
            return done
        time.sleep(3)
    print(f"could not commit {done}", file=sys.stderr)
    return []


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("spec", nargs="+", help="campaign spec files")
    p.add_argument("--keep", default="best", help="policies kept in model.pt, comma-separated")
    p.add_argument(
        "--drop-weights",
        action="append",
        default=[],
        metavar="PATTERN",
        help="commit matching finished runs (fnmatch on <campaign>/<run name>) "
        "without model.pt, recording its sha256 in model_removed.json",
    )
    p.add_argument("--every", type=float, default=0, help="seconds between passes (0: once)")
    p.add_argument(
        "--partial",
        action="store_true",
        help="commit the stopped runs at their checkpoints (once, at a session end)",
    )
    a = p.parse_args(argv)
    if a.partial and a.every:
        p.error("--partial runs once; drop --every")
    keep = a.keep.split(",")
    while True:
        for spec in a.spec:
            try:
                names = once(spec, keep, a.partial, tuple(a.drop_weights))
            except (OSError, ValueError) as e:  # a spec being edited: say so, try again later
                if not a.every:
                    raise
                print(f"{spec}: {e}; retrying in {a.every:g} s", file=sys.stderr, flush=True)
                names = []
            for name in names:
                print(f"committed {name}", flush=True)
        if not a.every:
            return 0
        time.sleep(a.every)


if __name__ == "__main__":
    sys.exit(main())
