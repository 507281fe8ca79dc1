"""Commit each finished run of a campaign as soon as it is done (run it in a loop beside one).

For every run of the spec whose state is 'done' (trained to its budget and evaluated) and whose
files are not committed yet: keep only the reported policy in model.pt (``--keep``, default
'best'; checkpoint.pt, never committed, still holds the final weights for a later resume),
then ``git commit`` exactly that run's small files (config.json, episodes.csv, validation.csv,
model.pt, eval*.json), and the README results table and report rebuilt from the committed runs
(``report/build_report.py --committed``), nothing else of the work tree.

    python scripts/commit_finished.py experiments/part1_matrix.toml            # once
    python scripts/commit_finished.py experiments/part1_matrix.toml --every 120  # loop
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dqnlib.campaign import parse_spec, run_state  # noqa: E402
from dqnlib.runs import atomic_torch_save, safe_load  # noqa: E402

FILES = ("config.json", "episodes.csv", "validation.csv", "model.pt")


def slim_model(path: Path, keep: list[str]) -> None:
    blob = safe_load(path)
    if set(blob["weights"]) <= set(keep):
        return
    blob["weights"] = {k: v for k, v in blob["weights"].items() if k in keep}
    atomic_torch_save(blob, path)


def git(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)


def once(spec: str, keep: list[str]) -> list[str]:
    campaign = parse_spec(ROOT / spec, results=ROOT / "results")
    done = []
    for run in campaign.runs:
        if run_state(campaign, run)[0] != "done":
            continue
        d = campaign.root / run.name
        paths = [d / f for f in FILES if (d / f).exists()] + sorted(d.glob("eval*.json"))
        rel = [str(p.relative_to(ROOT)) for p in paths]
        status = git("status", "--porcelain", "--", *rel).stdout.strip()
        if not status:
            continue  # committed already
        slim_model(d / "model.pt", keep)
        ev = json.loads((d / "eval.json").read_text()) if (d / "eval.json").exists() else {}
        msg = f"results: {campaign.name}/{run.name} (completed; 10-scenario mean "
        msg += f"{ev.get('mean', float('nan')):.1f})"
        for _ in range(10):  # another developer's commit may hold the index lock
            git("add", "--", *rel)
            r = git("commit", "-m", msg, "--", *rel)
            if r.returncode == 0:
                done.append(run.name)
                break
            time.sleep(3)
        else:
            print(f"could not commit {run.name}: {r.stderr.strip()}", file=sys.stderr)
    if done:
        rebuild_report(done)
    return done


def rebuild_report(names: list[str]) -> None:
    """README's results table and the report follow the committed runs (a test checks it)."""
    r = subprocess.run([sys.executable, "report/build_report.py", "--committed"], cwd=ROOT,
                       capture_output=True, text=True)  # fmt: skip
    if r.returncode != 0:
        print(f"report rebuild failed: {r.stderr.strip()[-500:]}", file=sys.stderr)
        return
    paths = ["README.md", "report/data.json", "report/report.pdf"]
    paths += [str(p.relative_to(ROOT)) for p in sorted((ROOT / "report/figures").glob("report_*"))]
    changed = [p for p in paths if git("status", "--porcelain", "--", p).stdout.strip()]
    if changed:
        for _ in range(10):
            git("add", "--", *changed)
            if git("commit", "-m", f"report: rebuilt with {', '.join(names)}", "--",
                   *changed).returncode == 0:  # fmt: skip
                return
            time.sleep(3)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("spec")
    p.add_argument("--keep", default="best", help="policies kept in model.pt, comma-separated")
    p.add_argument("--every", type=float, default=0, help="seconds between passes (0: once)")
    a = p.parse_args(argv)
    keep = a.keep.split(",")
    while True:
        for name in once(a.spec, keep):
            print(f"committed {name}", flush=True)
        if not a.every:
            return 0
        time.sleep(a.every)


if __name__ == "__main__":
    sys.exit(main())
