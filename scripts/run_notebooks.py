"""The main job: execute every notebook top to bottom in its default mode (committed runs, no
training), refresh report/figures/, rebuild report/report.pdf and the README's results table.

    python scripts/run_notebooks.py            # all notebooks, then the report
    python scripts/run_notebooks.py 01         # those whose name contains '01', then the report

Idempotent: a notebook is saved only if its normalized text changed (execution timestamps and
the kernel's version are stripped; outputs are deterministic), the report's data, figures and PDF
are byte-identical for the same results/, so running it twice leaves `git status` clean.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from dqnlib.notebook import execute_notebook  # noqa: E402


def main(argv: list[str]) -> int:
    books = sorted((ROOT / "notebooks").glob("*.ipynb"))
    if argv:
        books = [b for b in books if any(a in b.name for a in argv)]
    if not books:
        print(f"no notebooks match {argv}", file=sys.stderr)
        return 2
    for book in books:
        t = time.perf_counter()
        before = book.read_bytes()
        execute_notebook(book, out=book)
        same = "unchanged" if book.read_bytes() == before else "saved"
        print(f"executed {book.relative_to(ROOT)} in {time.perf_counter() - t:.0f} s ({same})")
    figs = sorted((ROOT / "report" / "figures").glob("*"))
    print(f"report/figures: {len(figs)} files")
    sys.path.insert(0, str(ROOT / "report"))
    import build_report  # the report reads the same runs and figures

    t = time.perf_counter()
    rc = build_report.main([])
    print(f"report built in {time.perf_counter() - t:.0f} s")
    return rc


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
