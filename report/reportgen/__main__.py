"""``python -m reportgen [--committed]`` (from report/): the same as report/build_report.py."""

import sys

from .build import main

sys.exit(main(sys.argv[1:]))
