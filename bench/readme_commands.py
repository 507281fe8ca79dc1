"""Time the README's two commands (the main job, the tests) and record it for the README.

Run a command in a directory (a fresh clone, as a user would have it), measure its wall time,
its own CPU time (its process tree, from ``getrusage(RUSAGE_CHILDREN)``) and how much of the
machine other processes used meanwhile (all busy CPU time from ``/proc/stat`` minus its own, in
cores), and append one record to ``bench/results/readme_commands.json``. For the tests it also
reads pytest's closing line (``443 passed, 3 warnings in 289.12s``): the count and pytest's own
duration. ``report/build_report.py`` writes the README's run-time lines from these records, so
no run time in the README is typed by hand.

    python bench/readme_commands.py main --cwd ../clone -- python scripts/run_notebooks.py
    python bench/readme_commands.py tests --cwd ../clone -- bash .ci/run
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "bench" / "results" / "readme_commands.json"
JOBS = ("main", "tests")

PYTEST_LINE = re.compile(r"=+ (?P<body>.*?\b(?P<passed>\d+) passed.*?) in (?P<secs>[\d.]+)s")


def busy_seconds() -> float:
    """CPU seconds all processes have spent busy since boot, summed over the cores."""
    with open("/proc/stat") as f:
        fields = [int(x) for x in f.readline().split()[1:]]
    user, nice, system, _idle, _iowait, irq, softirq, steal = (fields + [0] * 8)[:8]
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


def children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def parse_pytest(text: str) -> dict[str, float | int] | None:
    """pytest's closing summary: {'passed': N, 'pytest_s': seconds}, or None if absent.

    >>> parse_pytest("...\\n===== 443 passed, 3 warnings in 289.12s (0:04:49) =====\\n")
    {'passed': 443, 'pytest_s': 289.12}
    """
    hits = list(PYTEST_LINE.finditer(text))
    if not hits:
        return None
    m = hits[-1]
    return {"passed": int(m["passed"]), "pytest_s": float(m["secs"])}


def shown(cmd: list[str]) -> list[str]:
    """The command as recorded: an absolute path (this machine's) by its file name only.

    >>> shown(["/home/u/.venv/bin/python", "scripts/run_notebooks.py"])
    ['python', 'scripts/run_notebooks.py']
    """
    return [Path(c).name if Path(c).is_absolute() else c for c in cmd]


def measure(job: str, cmd: list[str], cwd: Path) -> dict:
    """Run ``cmd`` in ``cwd``; its record (the command's output goes through to ours)."""
    b0, c0, t0 = busy_seconds(), children_cpu(), time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)  # fmt: skip
    lines = []
    for line in proc.stdout:
        sys.stdout.write(line)
        lines.append(line)
    rc = proc.wait()
    wall = time.perf_counter() - t0
    own = children_cpu() - c0
    other = max(busy_seconds() - b0 - own, 0.0)
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True,
                            text=True).stdout.strip()  # fmt: skip
    rec = {
        "job": job,
        "command": " ".join(shown(cmd)),
        "returncode": rc,
        "wall_s": round(wall, 1),
        "cpu_s": round(own, 1),
        "other_cores": round(other / wall, 2) if wall > 0 else 0.0,
        "cores": os.cpu_count(),
        "commit": commit,
        "date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d"),
    }
    if job == "tests":
        rec |= parse_pytest("".join(lines)) or {}
    return rec


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("job", choices=JOBS, help="which README command this is")
    ap.add_argument("--cwd", type=Path, default=ROOT, help="where to run it (a fresh clone)")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.usage = "%(prog)s {main,tests} [--cwd DIR] [--out FILE] -- COMMAND ..."
    argv = sys.argv[1:] if argv is None else list(argv)
    if "--" not in argv or argv.index("--") == len(argv) - 1:
        ap.error("give the command after --")
    i = argv.index("--")
    a, cmd = ap.parse_args(argv[:i]), argv[i + 1 :]
    if not a.cwd.is_dir():
        ap.error(f"--cwd {a.cwd} is not a directory")
    rec = measure(a.job, cmd, a.cwd)
    if rec["returncode"] != 0:
        print(f"{cmd} failed (rc {rec['returncode']}): nothing recorded", file=sys.stderr)
        return rec["returncode"]
    if a.job == "tests" and "passed" not in rec:
        print("no pytest summary line in the output: nothing recorded", file=sys.stderr)
        return 1
    records = json.loads(a.out.read_text()) if a.out.exists() else []
    records.append(rec)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(records, indent=1) + "\n")
    print(json.dumps(rec))
    return 0


if __name__ == "__main__":
    sys.exit(main())
