"""How many pages the report takes once every planned CarRacing run is in: a temporary copy of
the repository whose results/ gets, for each run the campaign specs plan but the copy lacks, a
copy of a finished part1 run of the same control mode with the planned run's settings in its
config.json (900 runs get 100 + 100 test tracks from a doubled 50 + 50), then the report built
there. Nothing in this checkout changes. Exits 1 above the page limit.

    python scripts/report_pages_full.py            # prints the page count
    python scripts/report_pages_full.py --keep DIR  # leaves the filled copy in DIR to look at
"""

from __future__ import annotations

import argparse
import json
import random
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIMIT = 15
SPECS = ("experiments/part1_matrix.toml", "experiments/part1_study.toml",
         "experiments/part1_900.toml", "experiments/part1_900_levers.toml",
         "experiments/part1_900_rgb.toml")  # fmt: skip
COPY = ("dqnlib", "robotnav_env", "report", "experiments", "results", "bench", "README.md")
FLAGS = {"dqn": (False, False), "double": (True, False), "dueling": (False, True),
         "double_dueling": (True, True)}  # fmt: skip
SKIP = shutil.ignore_patterns("checkpoint.pt", "replay*", ".lock", "__pycache__", "*.pyc")
"""What a copied run (or data folder) leaves behind: its training state."""
CODE_SKIP = shutil.ignore_patterns("__pycache__", "*.pyc")
"""What a copied package leaves behind (its modules may be named replay*)."""


def finished(d: Path, evals: str = "eval_100.json") -> bool:
    try:
        meta = json.loads((d / "config.json").read_text())
    except (OSError, ValueError):
        return False
    return bool(meta.get("completed")) and (d / evals).exists()


def fill(root: Path, rng: random.Random) -> int:
    """Put a stand-in into every planned run dir under ``root`` that has no finished run."""
    sys.path.insert(0, str(root))
    from dqnlib.campaign import parse_spec

    part1 = root / "results" / "carracing" / "part1"
    models = {mode: [d for d in sorted(part1.iterdir()) if d.is_dir() and finished(d)
                     and ("continuous" in d.name) == (mode == "continuous")]
              for mode in ("discrete", "continuous")}  # fmt: skip
    n = 0
    for spec in SPECS:
        campaign = parse_spec(root / spec, results=root / "results")
        big = next((f for f in campaign.eval_files() if f not in ("eval.json", "eval_100.json")),
                   None)  # fmt: skip
        for run in campaign.runs:
            d = campaign.run_dir(run)
            if not campaign.trains(run) or finished(d, big or "eval_100.json"):
                continue
            if not models[run.mode]:
                raise SystemExit(f"no finished part1 {run.mode} run to stand in for {run.name}")
            src = rng.choice(models[run.mode])
            shutil.rmtree(d, ignore_errors=True)
            shutil.copytree(src, d, ignore=SKIP)
            meta = json.loads((src / "config.json").read_text())
            meta["dqn"].update(run.dqn)
            meta["dqn"]["double"], meta["dqn"]["dueling"] = FLAGS[run.method]
            meta["dqn"]["seed"] = run.seed
            meta.update(env=run.env, seed=run.seed, total_steps=run.steps, completed=True,
                        stop_reason="budget", steps_done=run.steps)  # fmt: skip
            (d / "config.json").write_text(json.dumps(meta))
            if big:
                ev = json.loads((d / "eval_100.json").read_text())
                for kind in ("static", "randomized"):
                    for k in ("returns", "lengths"):
                        ev[kind][k] = ev[kind][k] * 2
                    ev[kind]["seeds"] = list(range(len(ev[kind]["returns"])))
                ev["returns"] = ev["static"]["returns"] + ev["randomized"]["returns"]
                (d / big).write_text(json.dumps(ev))
                (d / "eval_100.json").unlink()
            n += 1
    return n


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--keep", type=Path, help="build in this dir and leave it there")
    a = p.parse_args(argv)
    work = a.keep or Path(tempfile.mkdtemp(prefix="report_full_"))
    try:
        for name in COPY:
            src, dst = ROOT / name, work / name
            if src.is_dir():
                skip = CODE_SKIP if name in ("dqnlib", "robotnav_env") else SKIP
                shutil.copytree(src, dst, ignore=skip, dirs_exist_ok=True)
            elif src.exists():
                shutil.copy2(src, dst)
        n = fill(work, random.Random(0))
        code = ("import sys; sys.path.insert(0, 'report'); "
                "from reportgen.build import build_data, compile_pdf; "
                "from reportgen.context import Context; from pypdf import PdfReader; "
                "ctx = Context(); "
                "print(len(PdfReader(compile_pdf(ctx, data=build_data(ctx))).pages))")  # fmt: skip
        out = subprocess.run([sys.executable, "-c", code], cwd=work, capture_output=True,
                             text=True)  # fmt: skip
        if out.returncode != 0:
            print(out.stderr[-2000:], file=sys.stderr)
            return 2
        pages = int(out.stdout.strip().splitlines()[-1])
        print(f"{n} planned runs stood in; the report takes {pages} pages (limit {LIMIT})")
        return 0 if pages <= LIMIT else 1
    finally:
        if a.keep is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
