"""Build the report: numbers from results/ (and bench/results/) -> report/data.json -> typst -> PDF.

    python report/build_report.py              # report/data.json, figures, report/report.pdf, README table
    python report/build_report.py --committed  # the same from the runs git tracks only

The generator is the package beside this file, report/reportgen/ (its __init__ describes its
modules); this entry point only runs its main, as ``import build_report; build_report.main([])``
does with report/ on sys.path.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = str(Path(__file__).resolve().parent)
if HERE not in sys.path:
    sys.path.insert(0, HERE)

from reportgen.build import main  # noqa: E402
from reportgen.context import Context  # noqa: E402

__all__ = ["Context", "main"]

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
