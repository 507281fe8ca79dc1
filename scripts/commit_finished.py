"""Commit each finished run of a campaign as soon as it is done (run it in a loop beside one).

For every run of the specs whose state is 'done' (trained to its budget and evaluated) and whose
files are not committed yet: keep only the reported policy in a model.pt of more than 1 MB
(``--keep``, default 'best'; checkpoint.pt, never committed, still holds the final weights for
a later resume; a small model.pt, e.g. a robot's MLP, keeps both of its policies),
then ``git commit`` exactly that run's small files (config.json, episodes.csv, validation.csv,
model.pt, eval*.json) and the campaign's frozen spec (which the report reads for the planned
seeds) with the README results table and report rebuilt from the committed runs
(``report/build_report.py --committed``) in one commit, nothing else of the work tree or of
git's index (commit_paths builds the commit in a temporary index). README.md goes in as HEAD
holds it with only its generated blocks (the results table, the run times) taken from the
rebuilt file, so an uncommitted prose edit of README.md stays uncommitted in the work tree.
The frozen spec beside the runs goes in as the work tree holds it (``prepare`` writes it at a
run's start; edit the spec in experiments/, not that copy).
The rebuild reads the template, the experiment specs and the timing records from the work
tree, so a commit (or snapshot) waits, saying why, while one of REPORT_INPUTS holds an
uncommitted edit: commit it first, and the next pass goes on.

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

``--snapshot-every SECONDS`` (with ``--every``, or once without it): besides, commit each run
that is training right now (state 'running') as it stood at its latest checkpoint, without
stopping it or touching its files: config.json marked stopped there (``completed: false``,
``steps_done``, ``stop_reason`` naming the snapshot), the logs cut to that step and model.pt's
'final' and ``--keep`` policies, written into git's index only (the work tree keeps the
trainer's files, so ``git status`` shows them modified until the run's next commit). A machine
lost mid-run then costs at most the time since the last snapshot: a fresh clone continues the
run from the snapshot like from a ``--partial`` commit (not exact; first discard the recovered
uncommitted files of the run with ``git checkout -- <run dir>``). At most one snapshot commit
per SECONDS, since each rebuilds the report beside the training:

    python scripts/commit_finished.py experiments/part1_900_rgb.toml --every 120 \
        --snapshot-every 1800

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
import contextlib
import fcntl
import fnmatch
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dqnlib.campaign import parse_spec, run_state  # noqa: E402
from dqnlib.runs import (  # noqa: E402
    atomic_torch_save,
    atomic_write_text,
    refuse_link,
    safe_load,
    truncate_rows,
)
from scripts.report_pages_full import LIMIT as PAGE_LIMIT  # noqa: E402  (the brief's 15 pages)

FILES = ("config.json", "episodes.csv", "validation.csv", "model.pt")
SLIM_ABOVE = 1_000_000
"""Bytes: a model.pt larger than this keeps only the ``--keep`` policies."""
REPORT_INPUTS = ("report/report.typ", "report/common.typ", "report/part2.typ",
                 "report/build_report.py", "report/reportgen",
                 "experiments", "bench/results", "dqnlib")  # fmt: skip
"""What ``build_report.py --committed`` reads from the work tree besides results/ (which it
reads as git's index holds it): a results commit waits while one of them differs from HEAD,
since its report would show that uncommitted edit."""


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
    record, model = refuse_link(run_dir / REMOVED), refuse_link(run_dir / "model.pt")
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
    atomic_write_text(record, json.dumps(info, indent=2) + "\n")  # never through a link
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


@contextlib.contextmanager
def commit_lock():
    """One committer at a time (several loops, one per spec, share the index and README)."""
    path = Path(git("rev-parse", "--git-dir").stdout.strip() or ".git")
    path = (path if path.is_absolute() else ROOT / path) / "commit_finished.lock"
    with open(path, "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


SNAPSHOT_REASON = "snapshot: committed at its checkpoint while it trained on"


def snapshot_files(run_dir: Path, keep: list[str]) -> dict[str, bytes] | None:
    """What a running run commits as it stood at its latest checkpoint, read without touching
    its files: name -> bytes of config.json (``completed: false``, the checkpoint's
    ``steps_done`` and ``frames_done``, ``stop_reason`` SNAPSHOT_REASON), episodes.csv and
    validation.csv cut to the checkpoint step, and model.pt keeping ``keep`` and 'final'.
    None where there is nothing to commit yet (no checkpoint) or model.pt is not that
    checkpoint's (the trainer writes it just after checkpoint.pt, and a newer checkpoint may
    have landed between the two reads): a later pass tries again."""
    import torch

    from dqnlib.runs import load_json, save_json

    ck_path, model_path = run_dir / "checkpoint.pt", run_dir / "model.pt"
    if not (ck_path.exists() and model_path.exists()):
        return None
    ck = safe_load(ck_path)
    final = safe_load(model_path)["weights"].get("final") or {}
    online = ck["agent"]["online"]
    if set(final) != set(online) or not all(
        torch.equal(final[k], online[k].to(final[k].dtype)) for k in final
    ):
        return None
    step, frames = int(ck["step"]), int(ck["frames"])
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        meta = load_json(run_dir / "config.json")
        meta.update(completed=False, stop_reason=SNAPSHOT_REASON, steps_done=step,
                    frames_done=frames)  # fmt: skip
        save_json(t / "config.json", meta)
        for name in ("episodes.csv", "validation.csv"):
            if (run_dir / name).exists():
                shutil.copyfile(run_dir / name, t / name)
        cut_logs(t, step)
        shutil.copyfile(model_path, t / "model.pt")
        slim_model(t / "model.pt", kept_policies(keep, partial=True))
        return {f.name: f.read_bytes() for f in sorted(t.iterdir())}


def git_bytes(*args: str, data: bytes) -> str:
    r = subprocess.run(["git", *args], cwd=ROOT, input=data, capture_output=True, check=True)
    return r.stdout.decode().strip()


GENERATED = re.compile(r"<!-- ([\w-]+):begin[^>]*-->.*?<!-- \1:end -->", re.S)
"""A generated block of README.md (report/build_report.py writes between its markers)."""


def readme_for_commit(head: str, built: str) -> str:
    """HEAD's README.md (``head``) with each generated block replaced by the rebuilt file's
    (``built``, the work tree's after ``build_report.py``): what a results commit holds, so
    that prose edited in the work tree but not committed stays out of it."""
    blocks = {m.group(1): m.group(0) for m in GENERATED.finditer(built)}
    return GENERATED.sub(lambda m: blocks.get(m.group(1), m.group(0)), head)


def commit_paths(msg: str, paths: list[str], blobs: dict[str, bytes] | None = None) -> bool:
    """Commit, on top of HEAD, ``paths`` as the work tree holds them (a deleted one: removed)
    and ``blobs`` (path -> bytes), and nothing else: the tree is built in a temporary index,
    so git's index and the rest of the work tree do not go in. README.md among ``paths``
    goes in as readme_for_commit makes it. Afterwards git's index holds the new HEAD at these
    paths. False where nothing changed or HEAD moved meanwhile (the caller tries again)."""
    blobs, paths = dict(blobs or {}), list(paths)
    if "README.md" in paths:
        paths.remove("README.md")
        head, built = git("show", "HEAD:README.md"), (ROOT / "README.md").read_text()
        text = readme_for_commit(head.stdout, built) if head.returncode == 0 else built
        blobs["README.md"] = text.encode()
    old = git("rev-parse", "-q", "--verify", "HEAD").stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "GIT_INDEX_FILE": str(Path(tmp) / "index")}

        def tmp_git(*args: str) -> str:
            r = subprocess.run(["git", *args], cwd=ROOT, env=env, capture_output=True,
                               text=True, check=True)  # fmt: skip
            return r.stdout.strip()

        try:
            tmp_git("read-tree", old)
            if paths:
                tmp_git("add", "-A", "--", *paths)
            for path, data in blobs.items():
                sha = git_bytes("hash-object", "-w", "--stdin", data=data)
                tmp_git("update-index", "--add", "--cacheinfo", f"100644,{sha},{path}")
            tree = tmp_git("write-tree")
        except subprocess.CalledProcessError as e:  # e.g. a path gone from disk and from HEAD
            print(f"git {e.cmd[1]} failed: {(e.stderr or '').strip()[-300:]}", file=sys.stderr)
            return False
    if tree == git("rev-parse", f"{old}^{{tree}}").stdout.strip():
        return False
    new = git("commit-tree", tree, "-p", old, "-m", msg).stdout.strip()
    if not new or git("update-ref", "-m", "commit: " + msg[:200], "HEAD", new, old).returncode:
        return False
    git("reset", "-q", "--", *paths, *blobs)  # the index: the new HEAD at these paths
    return True


def snapshot(spec: str, keep: list[str]) -> list[str]:
    """Commit every running run of ``spec`` at its latest checkpoint (snapshot_files), its
    blobs staged into git's index only, with the README table and report rebuilt from the
    index (``--committed``), in one commit; returns the labels committed. Nothing happens
    while something else is staged (that would go into this commit)."""
    campaign = parse_spec(ROOT / spec, results=ROOT / "results")
    if git("diff", "--cached", "--name-only").stdout.strip():
        print("snapshot skipped: the index holds staged changes", file=sys.stderr)
        return []
    if not report_inputs_clean("snapshot"):
        return []
    rel, labels, blobs = [], [], {}
    for run in campaign.runs:
        if not campaign.trains(run) or run_state(campaign, run)[0] != "running":
            continue
        d = campaign.run_dir(run)
        files = snapshot_files(d, keep)
        if files is None:
            continue
        staged = []
        for name, data in files.items():
            path = str((d / name).relative_to(ROOT))
            sha = git_bytes("hash-object", "-w", "--stdin", data=data)
            if git("rev-parse", "-q", "--verify", f"HEAD:{path}").stdout.strip() == sha:
                continue
            git("update-index", "--add", "--cacheinfo", f"100644,{sha},{path}")
            staged.append(path)
            blobs[path] = data
        if staged:
            steps = json.loads(files["config.json"])["steps_done"]
            labels.append(f"{run.name} at {steps:,} of {run.steps:,} steps")
            rel += staged
    if not rel:
        return []
    specs = [str(f.relative_to(ROOT)) for f in sorted(campaign.root.glob("spec.*"))]
    if specs:  # the report counts planned seeds in the frozen spec
        git("add", "--", *specs)
        rel += specs
    err = rebuild_report()
    err = f"report rebuild failed: {err}" if err is not None else report_overflow()
    if err is not None:  # a snapshot can wait; CI cannot take an overlong report
        git("reset", "-q", "--", *rel)
        print(f"no snapshot committed: {err}", file=sys.stderr)
        return []
    report = report_paths()
    msg = (f"results: {campaign.name} snapshot of running runs at their latest checkpoints, "
           f"labelled snapshots: {'; '.join(labels)}; the runs train on (logs cut to the "
           "checkpoint step, model.pt keeping its final weights)")  # fmt: skip
    if not commit_paths(msg, specs + report, blobs):
        git("reset", "-q", "--", *rel)
        print(f"could not commit the snapshot of {labels}", file=sys.stderr)
        return []
    return labels


def edited_report_inputs() -> list[str]:
    """The REPORT_INPUTS files that differ from HEAD (modified, staged or untracked)."""
    out = git("status", "--porcelain", "--untracked-files=all", "--", *REPORT_INPUTS).stdout
    return [line[3:] for line in out.splitlines()]


def report_inputs_clean(what: str) -> bool:
    """False (saying so on stderr) while the report's work-tree inputs hold edits."""
    edited = edited_report_inputs()
    if edited:
        print(f"{what} waits: the report would be built from uncommitted edits of "
              f"{', '.join(edited)}; commit or stash them", file=sys.stderr)  # fmt: skip
    return not edited


def rebuild_report() -> str | None:
    """README table and report from the runs git's index holds; None, or what went wrong."""
    r = subprocess.run([sys.executable, "report/build_report.py", "--committed"], cwd=ROOT,
                       capture_output=True, text=True)  # fmt: skip
    return None if r.returncode == 0 else r.stderr.strip()[-500:]


def report_overflow() -> str | None:
    """None, or what is wrong with the rebuilt report.pdf: more pages than PAGE_LIMIT (a run's
    labels can push it over: trim the report before CI runs)."""
    pdf = ROOT / "report" / "report.pdf"
    if not pdf.is_file():
        return None
    from pypdf import PdfReader

    n = len(PdfReader(pdf).pages)
    return (
        f"report/report.pdf takes {n} pages (limit {PAGE_LIMIT}): trim it"
        if n > PAGE_LIMIT
        else None
    )


def report_paths() -> list[str]:
    """The README and report files that a rebuild changed."""
    report = ["README.md", "results/README.md", "report/data.json", "report/report.pdf"]
    report += [str(p.relative_to(ROOT)) for p in sorted((ROOT / "report/figures").glob("report_*"))]
    return [p for p in report if git("status", "--porcelain", "--", p).stdout.strip()]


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
    if not done or not report_inputs_clean(f"commit of {', '.join(done)}"):
        return []
    for frozen in sorted(campaign.root.glob("spec.*")):  # the report counts planned seeds in it
        rel.append(str(frozen.relative_to(ROOT)))
    # staged runs (a removed model.pt: its deletion) count as committed for build_report --committed
    git("add", "-A", "--", *rel)
    err = rebuild_report()
    if err is not None:
        git("reset", "-q", "--", *rel)
        print(f"report rebuild failed, nothing committed: {err}", file=sys.stderr)
        return []
    report = report_paths()
    over = report_overflow()  # finished runs go in all the same: results first
    if over:
        print(f"warning: {over} before CI runs", file=sys.stderr)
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
    for _ in range(10):  # another developer's commit may have moved HEAD meanwhile
        if commit_paths(msg, rel + report):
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
    p.add_argument(
        "--snapshot-every",
        type=float,
        default=0,
        metavar="SECONDS",
        help="also commit each running run at its latest checkpoint, at most once per SECONDS "
        "(without --every: once now)",
    )
    a = p.parse_args(argv)
    if a.partial and a.every:
        p.error("--partial runs once; drop --every")
    if a.partial and a.snapshot_every:
        p.error("--partial commits stopped runs; --snapshot-every is for running ones")
    if a.snapshot_every < 0 or a.every < 0:
        p.error(
            "--every and --snapshot-every take seconds >= 0, "
            f"not {min(a.every, a.snapshot_every):g}"
        )
    keep = a.keep.split(",")
    last_snapshot = -float("inf")
    while True:
        snap = a.snapshot_every > 0 and time.monotonic() - last_snapshot >= a.snapshot_every
        for spec in a.spec:
            try:
                with commit_lock():
                    names = once(spec, keep, a.partial, tuple(a.drop_weights))
                    names += snapshot(spec, keep) if snap else []
            # a spec being edited, or git busy: say so, try again later
            except (OSError, ValueError, subprocess.SubprocessError) as e:
                if not a.every:
                    raise
                print(f"{spec}: {e}; retrying in {a.every:g} s", file=sys.stderr, flush=True)
                names = []
            for name in names:
                print(f"committed {name}", flush=True)
        if snap:
            last_snapshot = time.monotonic()
        if not a.every:
            return 0
        time.sleep(a.every)


if __name__ == "__main__":
    sys.exit(main())
