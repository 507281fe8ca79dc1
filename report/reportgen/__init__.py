"""The report generator: numbers from results/ (and bench/results/) -> report/data.json ->
typst -> report/report.pdf, and the README's generated blocks.

`report/report.typ` is a fixed template; everything it prints that depends on a run comes from
`data.json`, written here. Sentences that compare two numbers are generated from them (the
generator picks "higher"/"lower"/"cannot be told apart" from a bootstrap interval of the
difference), so the text cannot contradict the tables. Runs are discovered by walking
`results/<part>/` for folders holding `config.json` and `episodes.csv` (a campaign's runs live one
level deeper, `results/carracing/<campaign>/<run>/`); data that does not exist yet is reported as
missing in one line. The fonts are the ones compiled into the `typst` wheel (no system fonts).

Modules, in the report's order: context (the paths of a build), goals (goals.toml: the goals
and adopted recipes), text and stats (formatting, bootstrap comparisons), runs (the runs on
disk), part1, pilot and methods (the method x mode comparison), towards900, levers and laps
(the 900 recipe), study (the hyperparameter study), settings (the settings tables), part2
(robot navigation), figures, bench (the appendix), readme (the README's blocks), build (main).
"""

import sys

from .context import ROOT

if str(ROOT) not in sys.path:  # dqnlib and robotnav_env from this checkout
    sys.path.insert(0, str(ROOT))
