"""The main job: execute every notebook top to bottom in its default mode (committed runs, no
training), save them with their outputs, refresh report/figures/ and rebuild the report.

    python scripts/run_notebooks.py            # all notebooks
    python scripts/run_notebooks.py 01         # those whose name contains '01'
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from dqnlib.notebook import execute_notebook

ROOT = Path(__file__).resolve().parent.parent


def main(argv: list[str]) -> int:
    books = sorted((ROOT / "notebooks").glob("*.ipynb"))
    if argv:
        books = [b for b in books if any(a in b.name for a in argv)]
    if not books:
        print(f"no notebooks match {argv}", file=sys.stderr)
        return 2
    for book in books:
        t = time.perf_counter()
        execute_notebook(book, out=book)
        print(f"executed {book.relative_to(ROOT)} in {time.perf_counter() - t:.0f} s")
    figs = sorted((ROOT / "report" / "figures").glob("*"))
    print(f"report/figures: {len(figs)} files")
    sys.path.insert(0, str(ROOT / "report"))
    import build_report  # the report reads the same runs and figures

    return build_report.main()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
