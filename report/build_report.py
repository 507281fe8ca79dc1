"""Build the report: numbers from results/ (and bench/results/) -> report/data.json -> typst -> PDF.

    python report/build_report.py              # report/data.json, figures, report/report.pdf, README table
    python report/build_report.py --committed  # the same from the runs git tracks only

`report/report.typ` is a fixed template; everything it prints that depends on a run comes from
`data.json`, written here. Sentences that compare two numbers are generated from them (the
generator picks "higher"/"lower"/"cannot be told apart" from a bootstrap interval of the
difference), so the text cannot contradict the tables. Runs are discovered by walking
`results/<part>/` for folders holding `config.json` and `episodes.csv` (a campaign's runs live one
level deeper, `results/carracing/<campaign>/<run>/`); data that does not exist yet is reported as
missing in one line. The fonts are the ones compiled into the `typst` wheel (no system fonts).
"""

from __future__ import annotations

import ast
import json
import math
import re
import sys
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

# one bootstrap for the notebook, README and report: the same returns, the same interval
from dqnlib.analysis import boot_means, bootstrap_ci, estimate, inexact_resumes, iqm  # noqa: E402

REPORT = ROOT / "report"
FIG = REPORT / "figures"
RESULTS = ROOT / "results"
WINDOW = 20  # the brief's 20-episode rolling mean
GOAL = 200.0  # the brief's bar
METHOD_NAMES = {
    "dqn": "DQN",
    "double": "Double DQN",
    "dueling": "Dueling DQN",
    "double_dueling": "Double Dueling DQN",
}


# ----------------------------------------------------------------------------- small helpers
def esc(text: object) -> str:
    """Text -> typst markup that prints it literally."""
    out = str(text)
    for ch in "\\#*_@<>$`[]~":
        out = out.replace(ch, "\\" + ch)
    return out


def code(text: object) -> str:
    return "`" + str(text).replace("`", "'") + "`"


def fmt(x: float | None, digits: int = 0) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:,.{digits}f}".replace("-", "−")


def ci_txt(est: tuple[float, float, float], digits: int = 0) -> str:
    m, lo, hi = est
    return f"{fmt(m, digits)} [{fmt(lo, digits)}, {fmt(hi, digits)}]"


def pct(x: float, digits: int = 0) -> str:
    return f"{100 * x:.{digits}f} %"


def pct1(x: float) -> str:
    """A percentage with one decimal: Part II's goals (99 %, 95 %) need it."""
    return pct(x, 1)


def load(path: Path):
    try:
        return json.loads(path.read_text()) if path.is_file() else None
    except json.JSONDecodeError:
        return None


def read_episodes(run: Path) -> list[dict]:
    from dqnlib.runs import read_episodes as _read

    try:
        return _read(run)
    except (FileNotFoundError, ValueError, KeyError):
        return []


def rolling(values, window: int = WINDOW) -> np.ndarray:
    from dqnlib.runs import rolling_mean

    return rolling_mean(values, window)


# ----------------------------------------------------------------------------- statistics
def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float, float]:
    """Rate k/n with its Wilson 95 % interval.

    >>> [round(x, 3) for x in wilson(42, 100)]
    [0.42, 0.328, 0.518]
    """
    if n == 0:
        return (float("nan"),) * 3
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (p, max(0.0, mid - half), min(1.0, mid + half))


def n_txt(groups: list[list[float]]) -> str:
    sizes = sorted({len(g) for g in groups if len(g)})
    k = sum(1 for g in groups if len(g))
    per = "/".join(map(str, sizes))
    return f"n = {k} seed{'s' if k != 1 else ''} × {per} tracks"


def difference(a: str, ga: list[list[float]], b: str, gb: list[list[float]], what: str):
    """(mean a, mean b, 95 % bootstrap CI low, high of a - b), seeds then tracks resampled."""
    ma, mb = np.mean([np.mean(g) for g in ga]), np.mean([np.mean(g) for g in gb])
    d = boot_means(ga, a + "|" + what) - boot_means(gb, b + "|" + what)
    lo, hi = np.percentile(d, [2.5, 97.5])
    return float(ma), float(mb), float(lo), float(hi)


def compare(
    a: str, ga: list[list[float]], b: str, gb: list[list[float]], what: str, unit: str = ""
) -> str:
    """One sentence comparing two sets of returns, its verb chosen by the difference's 95 % CI.

    >>> s = compare("A", [[10, 11, 12]], "B", [[0, 1, 2]], "on test tracks")
    >>> "higher" in s and "CI" in s
    True
    >>> "cannot be told apart" in compare("A", [[0, 10]], "B", [[1, 9]], "here")
    True
    """
    ma, mb, lo, hi = difference(a, ga, b, gb, what)
    diff = f"difference {fmt(ma - mb)}{unit}, 95 % CI [{fmt(lo)}, {fmt(hi)}]"
    sizes = f"{n_txt(ga)} vs {n_txt(gb)}"
    if lo > 0 or hi < 0:
        verb = "higher" if lo > 0 else "lower"
        return f"{a} scores {verb} than {b} {what}: {fmt(ma)} vs {fmt(mb)} ({diff}; {sizes})."
    return (
        f"{a} and {b} cannot be told apart {what}: {fmt(ma)} vs {fmt(mb)} ({diff}, which "
        f"includes 0; {sizes})."
    )


def signed(x: float, digits: int = 0) -> str:
    """A number with its sign, rounded, never '-0'.

    >>> signed(-0.3), signed(2.6), signed(-1.5), signed(0.26, 1), signed(-0.04, 1)
    ('+0', '+3', '-2', '+0.3', '+0.0')
    """
    v = round(x, digits) + 0.0  # + 0.0 turns -0.0 into 0.0
    return f"{v:+.{digits}f}"


def rate_difference(a: str, oa: list[str], b: str, ob: list[str], what: str):
    """(success rate a, rate b, 95 % bootstrap CI low, high of a - b) over start/goal pairs."""
    xa = np.array([o == "success" for o in oa], dtype=float)
    xb = np.array([o == "success" for o in ob], dtype=float)
    d = boot_means([xa], a + "|" + what) - boot_means([xb], b + "|" + what)
    lo, hi = np.percentile(d, [2.5, 97.5])
    return float(xa.mean()), float(xb.mean()), float(lo), float(hi)


def compare_rates(a: str, oa: list[str], b: str, ob: list[str], what: str) -> str:
    """Success rates of two runs (outcome lists), compared by a bootstrap CI of the difference."""
    xa = np.array([o == "success" for o in oa], dtype=float)
    xb = np.array([o == "success" for o in ob], dtype=float)
    d = boot_means([xa], a + "|" + what) - boot_means([xb], b + "|" + what)
    lo, hi = np.percentile(d, [2.5, 97.5])
    diff = (f"difference {signed(100 * (xa.mean() - xb.mean()))} points, 95 % CI "
            f"[{signed(100 * lo)}, {signed(100 * hi)}]")  # fmt: skip
    sizes = f"n = {len(xa)} and {len(xb)} start/goal pairs"
    if lo > 0 or hi < 0:
        verb = "more" if lo > 0 else "fewer"
        return f"{a} reaches {verb} goals than {b} {what}: {pct(xa.mean())} vs {pct(xb.mean())} ({diff}; {sizes})."
    return (
        f"{a} and {b} cannot be told apart {what}: {pct(xa.mean())} vs {pct(xb.mean())} "
        f"({diff}, which includes 0; {sizes})."
    )


# ----------------------------------------------------------------------------- runs on disk
@dataclass
class Run:
    path: Path
    part: str
    meta: dict
    episodes: list[dict]
    evals: dict[str, dict] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.path.relative_to(RESULTS / self.part).as_posix()

    @property
    def campaign(self) -> str:
        parent = self.path.parent.relative_to(RESULTS / self.part).as_posix()
        return "" if parent == "." else parent

    @property
    def dqn(self) -> dict:
        return self.meta.get("dqn", {})

    @property
    def env(self) -> dict:
        return self.meta.get("env", {})

    @property
    def method(self) -> str:
        flags = (bool(self.dqn.get("double")), bool(self.dqn.get("dueling")))
        return {
            (False, False): "dqn",
            (True, False): "double",
            (False, True): "dueling",
            (True, True): "double_dueling",
        }[flags]

    @property
    def steps(self) -> int:
        return int(self.episodes[-1]["steps"]) if self.episodes else 0

    @property
    def frames(self) -> int:
        return int(self.episodes[-1]["frames"]) if self.episodes else 0

    @property
    def budget(self) -> int:
        return int(self.meta.get("total_steps") or 0)

    @property
    def completed(self) -> bool:
        """A ``completed`` field (config.json or eval.json) wins; else steps logged >= budget.

        The last episode ends at most one episode short of the budget, so a run within one
        episode length of it counts as complete."""
        for src in (self.meta, *self.evals.values()):
            if isinstance(src, dict) and "completed" in src:
                return bool(src["completed"])
        longest = max((int(e["length"]) for e in self.episodes), default=0)
        return self.budget > 0 and self.steps + longest >= self.budget

    @property
    def seed(self):
        return self.meta.get("seed", self.dqn.get("seed"))

    @property
    def returns(self) -> np.ndarray:
        return np.array([e["return"] for e in self.episodes], dtype=float)

    def best20(self) -> float:
        r = self.returns
        return float(rolling(r)[WINDOW - 1 :].max()) if len(r) >= WINDOW else float("nan")

    def last20(self) -> float:
        r = self.returns
        return float(r[-WINDOW:].mean()) if len(r) else float("nan")

    def wall_s(self) -> float:
        return float(self.episodes[-1]["wall_time"]) if self.episodes else 0.0


COMMITTED_ONLY = False  # --committed: results/ as git's index has it (set_committed)
SNAPSHOT = ROOT / "build" / "committed"  # where set_committed(True) exports it (ignored)


def set_committed(on: bool) -> None:
    """``--committed``: read results/ as git's index holds it, from a fresh export of its
    tracked files under build/committed/ (``git checkout-index``). A run not in git does not
    show; a committed run that goes on training in this checkout (a resumed partial run) shows
    its committed state, not the work tree's, so a README built now matches a clean clone."""
    import shutil
    import subprocess

    global COMMITTED_ONLY, RESULTS
    COMMITTED_ONLY = bool(on)
    RESULTS = ROOT / "results"
    if not on:
        return
    shutil.rmtree(SNAPSHOT, ignore_errors=True)
    files = subprocess.run(["git", "ls-files", "-z", "--", "results"], cwd=ROOT,
                           capture_output=True, check=True).stdout  # fmt: skip
    subprocess.run(["git", "checkout-index", "-z", "--stdin", f"--prefix={SNAPSHOT}/"],
                   input=files, cwd=ROOT, capture_output=True, check=True)  # fmt: skip
    RESULTS = SNAPSHOT / "results"


def tracked(paths: list[Path]) -> set[Path]:
    import subprocess

    if COMMITTED_ONLY:  # the snapshot holds git's files only
        return {p.resolve() for p in paths if p.exists()}
    out = subprocess.run(
        ["git", "ls-files", "-z", "--", *map(str, paths)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return {(ROOT / p).resolve() for p in out.split("\0") if p}


def discover(part: str) -> list[Run]:
    """Every run directory under results/<part>/ (any depth), sorted by its relative path."""
    base = RESULTS / part
    runs = []
    if not base.is_dir():
        return runs
    configs = sorted(base.rglob("config.json"))
    if COMMITTED_ONLY:
        keep = tracked(configs)
        configs = [c for c in configs if c.resolve() in keep]
    for cfg in configs:
        d = cfg.parent
        if not (d / "episodes.csv").is_file():
            continue
        meta = load(cfg) or {}
        evals = {p.name: e for p in sorted(d.glob("eval*.json")) if (e := load(p)) is not None}
        runs.append(Run(d, part, meta, read_episodes(d), evals))
    return runs


def seeds_budget_txt(members: list[Run]) -> str:
    """A cell's (or configuration's) budgets in one short text: the run's own for one run,
    else how many seeds completed their budget, the stopped ones' steps and the completed
    ones' inexact resumes."""
    if len(members) == 1:
        return budget_txt(members[0])
    done = [m for m in members if m.completed]
    budgets = sorted({m.budget for m in members if m.budget})
    text = f"{len(done)} of {len(members)} complete"
    if len(budgets) == 1:
        text += f" ({budgets[0]:,} each)"
    # the stopped seeds, and the completed ones that were not continued exactly
    shown = [m for m in members if not m.completed or inexact_resumes_txt(m)]
    if shown:
        text += "; " + "; ".join(
            f"seed {m.seed}: {budget_txt(m) if not m.completed else inexact_resumes_txt(m)}"
            for m in shown
        )
    return text


def budget_share(run: Run) -> float:
    """The share of its budget a run has trained (0 without a budget)."""
    return run.steps / run.budget if run.budget else 0


def budget_txt(run: Run) -> str:
    inexact = inexact_resumes_txt(run)
    if run.completed:
        return f"{run.steps:,} (complete{'; ' + inexact if inexact else ''})"
    share = budget_share(run)
    # a snapshot (scripts/commit_finished.py --snapshot-every): committed while it trained on
    still = str(run.meta.get("stop_reason") or "").startswith("snapshot")
    return (
        f"{run.steps:,} of {run.budget:,}: "
        + (f"at {share:.0%}, training on (a snapshot)" if still else f"stopped at {share:.0%}")
        + (f" ({inexact})" if inexact else "")
    )


def inexact_resumes_txt(run: Run, brief: bool = False) -> str:
    """The resumes config.json records that did not continue the run exactly (the replay
    refilled with the current policy, or a restart from step 0), or ''. ``brief`` (the lever
    table, page limit): their steps only, as 'resumed inexactly at ...'."""
    rs = inexact_resumes(run.meta)
    if not rs:
        return ""
    if brief:
        return "resumed inexactly at " + ", ".join(f"{int(r.get('step', 0)):,}" for r in rs)
    what = {"refilled": "replay refilled", "restart": "restarted from 0"}

    def how(r: dict) -> str:  # "from": "model.pt": its checkpoint was gone (a fresh clone)
        if r.get("from") == "model.pt":
            return "from its committed float16 weights: optimizer new, replay refilled"
        return what[r["replay"]]

    return "resumed " + ", ".join(f"at {int(r.get('step', 0)):,} ({how(r)})" for r in rs)


# ----------------------------------------------------------------------------- Part I
def control_of(run: Run) -> str:
    env = run.env
    if env.get("continuous"):
        return f"continuous ({env.get('action_set') or 'basic5'})"
    return "discrete"


def colours_of(run: Run) -> str:
    """The training colours, and RGB frames where the run does not see gray ones."""
    kind = "random colours" if run.env.get("randomize") else "standard colours"
    return kind + (", RGB frames" if run.env.get("grayscale") is False else "")


def cell_of(run: Run) -> str:
    """The (method, control, training colours) a run belongs to; seeds of a cell are pooled."""
    label = f"{METHOD_NAMES[run.method]}, {control_of(run)}, {colours_of(run)}"
    return f"{label} [{run.campaign}]" if run.campaign else label


def carracing_evals(run: Run) -> dict[tuple[str, str], dict]:
    """(protocol, policy) -> eval dict; protocol 'brief' (5 + 5 tracks) or 'large' (more)."""
    out: dict[tuple[str, str], dict] = {}
    for _, ev in sorted(run.evals.items()):
        if not ("static" in ev and "randomized" in ev):
            continue
        n_s, n_r = len(ev["static"]["returns"]), len(ev["randomized"]["returns"])
        proto = "brief" if (n_s, n_r) == (5, 5) else "large"
        out.setdefault((proto, ev.get("policy", "best")), ev)
    return out


def eval_groups(runs: list[Run], proto: str, policy: str, kind: str = "all") -> list[list[float]]:
    groups = []
    for r in runs:
        ev = carracing_evals(r).get((proto, policy))
        if ev:
            if kind == "all":
                groups.append(ev["static"]["returns"] + ev["randomized"]["returns"])
            else:
                groups.append(ev[kind]["returns"])
    return groups


def action_set_pilot_900() -> str:
    """One sentence on the second pilot (issue 13's action set), from its JSON."""
    pilot = load(RESULTS / "carracing" / "action_set_pilot_900.json")
    if not isinstance(pilot, dict) or "summary" not in pilot:
        return ""
    shared = pilot["summary"]["shared"]
    best = max(shared, key=lambda k: shared[k]["mean_return"])
    b = shared[best]
    others = ", ".join(
        f"`{k}` {fmt(v['mean_return'], 0)}"
        + (
            f" (paired {signed(-v['paired_diff_from_best']['mean'], 1)} "
            f"[{signed(-v['paired_diff_from_best']['ci95'][1], 1)}, "
            f"{signed(-v['paired_diff_from_best']['ci95'][0], 1)}])"
            if v.get("paired_diff_from_best") else ""
        )
        for k, v in shared.items() if k != best
    )  # fmt: skip
    ref = pilot["summary"]["per_set"].get("exact_continuous")
    text = (
        f"A second pilot for issue 13's longer recipe (`results/carracing/"
        f"action_set_pilot_900.json`, {b['tracks']} other tracks, faster target speeds in the "
        f"tuning grid) ranks `{best}` first: {ci_txt((b['mean_return'], *b['ci95']))}, laps "
        f"{b['laps_completed_text']}; {others}"
    )
    if ref:
        text += f"; the exact continuous command {fmt(ref['mean_return'], 0)}"
    return text + "."


def action_set_pilot() -> dict | None:
    """The action-set pilot (experiments/action_set_pilot.py): a scripted driver per set."""
    pilot = load(RESULTS / "carracing" / "action_set_pilot.json")
    if not isinstance(pilot, dict) or "summary" not in pilot:
        return None
    shared = pilot["summary"]["shared"]
    rows = []
    for name, v in shared.items():
        diff = v.get("paired_diff_from_best")
        rows.append(
            [
                name,
                ci_txt((v["mean_return"], *v["ci95"])),
                v["laps_completed_text"],
                fmt(v["mean_tiles_fraction"] * 100, 1) + " %",
                "best"
                if diff is None
                else ci_txt((-diff["mean"], *(-x for x in diff["ci95"][::-1]))),
            ]
        )
    best = max(shared, key=lambda k: shared[k]["mean_return"])
    return {
        "table": {
            "header": ["action set", "mean return [95 % CI]", "laps", "tiles",
                       f"minus {best}, same tracks [95 % CI]"],
            "rows": rows,
        },
        "n": shared[best]["tracks"],
        "best": best,
        "conclusion": pilot.get("conclusion", ""),
        "second": action_set_pilot_900(),
    }  # fmt: skip


def mode_scale_sentence(cells: dict[str, list[Run]]) -> str:
    """For scale: the pilot's scripted driver through each mode's action set against the best
    part1 cell of that mode (standard colours, completed seeds) on the standard-colour tracks of
    the larger test set; '' when either side is missing."""
    pilot = load(RESULTS / "carracing" / "action_set_pilot.json")
    if not isinstance(pilot, dict) or "summary" not in pilot:
        return ""
    shared = pilot["summary"]["shared"]
    best: dict[str, tuple] = {}  # mode -> (estimate, cell, seeds, tracks per seed, pilot set)
    for cell, members in cells.items():
        r = members[0]
        if r.campaign != "part1" or r.env.get("randomize"):
            continue
        groups = eval_groups([m for m in members if m.completed], "large", "best", "static")
        pset = r.env.get("action_set") or "basic5" if r.env.get("continuous") else "discrete"
        if not groups or pset not in shared:
            continue
        mode = "continuous" if r.env.get("continuous") else "discrete"
        est = estimate(groups)
        if mode not in best or est[0] > best[mode][0][0]:
            best[mode] = (est, cell.split(" [")[0], len(groups), len(groups[0]), pset)
    if not best:
        return ""
    modes = [m for m in ("discrete", "continuous") if m in best]
    n = shared[best[modes[0]][4]]["tracks"]
    sets = " and ".join(
        f"{ci_txt((shared[best[m][4]]['mean_return'], *shared[best[m][4]]['ci95']))} through "
        f"`{best[m][4]}`" for m in modes)  # fmt: skip
    agents = " and ".join(
        f"{ci_txt(best[m][0])} in {m} mode ({esc(best[m][1])}, {best[m][2]} seed(s) x "
        f"{best[m][3]} tracks)" for m in modes)  # fmt: skip
    return (
        f"For scale, the pilot's scripted driver (privileged car state and track line, no "
        f"learning, {n} pilot tracks) scores {sets}; the best learned cells score {agents} on "
        "the standard-colour tracks of the larger test set (other tracks: a scale, not a bound)."
    )


def group_cells(runs: list[Run]) -> dict[str, list[Run]]:
    cells: dict[str, list[Run]] = {}
    for r in runs:
        cells.setdefault(cell_of(r), []).append(r)
    return cells


def cell_label(cell: str, members: list[Run]) -> str:
    """A cell's name in a table, marked when one of its runs stopped before its budget."""
    return cell + ("" if all(r.completed for r in members) else " (stopped early)")


def is_study(run: Run) -> bool:
    """A run that varies one factor around a baseline (a study's or a levers campaign's
    ``<factor>=<value>-...`` run), or any run of a study campaign: never pooled with the main
    runs of its method and mode."""
    return "=" in run.path.name or any(
        w in run.campaign.lower() for w in ("study", "sweep", "hparam", "ablation")
    )


def part1_data() -> dict:
    from dqnlib.carracing import ACTION_SETS, DEFAULTS, DISCRETE_ACTIONS

    runs = [r for r in discover("carracing") if not is_study(r)]
    cells = group_cells(runs)
    d: dict = {"n_runs": len(runs), "n_cells": len(cells)}

    # action sets used
    used = sorted({r.env.get("action_set") or "basic5" for r in runs if r.env.get("continuous")})
    inside = {
        "nothing": (0, 0, 0),
        "left": (-0.6, 0, 0),
        "right": (0.6, 0, 0),
        "gas": (0, 0.2, 0),
        "brake": (0, 0, 0.8),
    }

    def vec(v) -> str:
        return "[" + ", ".join(f"{x:g}" for x in v) + "]"

    rows = [
        [
            "discrete (env's own)",
            "; ".join(f"{i} {n} {vec(inside[n])}" for i, n in enumerate(DISCRETE_ACTIONS)),
        ]
    ]
    rows += [[f"continuous, {name}", "; ".join(f"{i} {vec(v)}"
                                               for i, v in enumerate(ACTION_SETS[name]))]
             for name in used]  # fmt: skip
    d["actions"] = {"header": ["mode / set", "actions: index [steer, gas, brake]"], "rows": rows}
    d["pilot"] = action_set_pilot()
    d["mode_scale"] = mode_scale_sentence(cells)

    # runs table
    rows = []
    for members in cells.values():  # one row per cell: its seeds' runs summed or averaged
        r, n = members[0], len(members)
        rows.append(
            [
                r.name if n == 1 else f"{r.campaign}/{r.path.name.rsplit('-s', 1)[0]}-s*",
                METHOD_NAMES[r.method],
                control_of(r),
                colours_of(r),
                ", ".join(str(x.seed) for x in members),
                seeds_budget_txt(members),
                f"{sum(x.frames for x in members):,}",
                str(sum(len(x.episodes) for x in members)),
                f"{sum(x.wall_s() for x in members) / 60:.0f}",
                fmt(float(np.mean([x.best20() for x in members])), 0),
                fmt(float(np.mean([x.last20() for x in members])), 0),
            ]
        )
    d["runs"] = {
        "header": [
            "run(s)",
            "method",
            "control",
            "training colours",
            "seeds",
            "agent steps of budget",
            "env frames (sum)",
            "episodes (sum)",
            "wall min (sum)",
            f"best {WINDOW}-ep mean",
            f"last {WINDOW}-ep mean",
        ],
        "rows": rows,
    }
    unfinished = [r.name for r in runs if not r.completed]
    d["unfinished"] = (
        f"{len(unfinished)} of {len(runs)} runs stopped before their step budget ("
        + ", ".join(code(n) for n in unfinished)
        + "): their numbers describe a shorter training than the budget in @tab:hp-car and are labelled as such."
        if unfinished
        else f"All {len(runs)} runs used their full step budget."
    )

    # evaluation table: per cell and policy, 10-scenario and large evaluation, static / random
    rows = []
    for cell, members in cells.items():
        policies = sorted(
            {p for r in members for (_, p) in carracing_evals(r)}, key=lambda p: p != "best"
        )
        for pol in policies:
            row = [cell, pol]
            for proto in ("brief", "large"):
                for kind in ("static", "randomized"):
                    g = eval_groups(members, proto, pol, kind)
                    row.append(ci_txt(estimate(g)) if g else "–")
                g = eval_groups(members, proto, pol)
                row.append(n_txt(g).removeprefix("n = ") if g else "–")
            row[0] = cell_label(cell, members)
            rows.append(row)
    d["eval"] = {
        "header": [
            "cell",
            "policy",
            "10-scen. static",
            "10-scen. random",
            "n",
            "large static",
            "large random",
            "n",
        ],
        "rows": rows,
    }
    per = []  # one row per cell: each scenario's return averaged over the cell's seeds
    for cell, members in cells.items():
        evs = [e for r in members if (e := carracing_evals(r).get(("brief", "best")))]
        if not evs:
            continue
        scen = np.mean([e["static"]["returns"] + e["randomized"]["returns"] for e in evs], axis=0)
        scen_txt = [fmt(float(v)) for v in scen]
        per.append([cell_label(cell, members), str(len(evs)), *scen_txt, fmt(float(scen.mean()))])
    d["per_scenario"] = {
        "header": [
            "cell",
            "seeds",
            *(f"S{i}" for i in range(1, 6)),
            *(f"R{i}" for i in range(1, 6)),
            "mean",
        ],
        "rows": per,
    }
    d["eval_text"] = eval_sentences(cells)
    d["method_text"] = method_sentences(cells)
    d["method_table"] = method_table(cells)
    d["campaign_table"] = campaign_table(cells)
    d["q_text"] = q_gap_sentences(cells)
    d["q_table"] = q_gap_table(cells)
    d["has_validation"] = any(validation_rows(r) for r in runs)
    reached = [r for r in runs if r.last20() > GOAL]
    stopped = [r for r in reached if not r.completed]
    missed = [r for r in runs if r not in reached]
    goal_head = (
        f"{len(reached)} of {len(runs)} CarRacing runs meet the brief's bar, a mean training "
        f"return above {GOAL:.0f} over their last {WINDOW} episodes"
        + (" (not: " + ", ".join(code(r.name) for r in missed) + ")" if missed else "")
        + (f"; {len(stopped)} of them stopped before their budget, so theirs are the last "
           f"{WINDOW} episodes so far" if stopped else "")
    )  # fmt: skip
    # the body's sentence follows p1.unfinished, which names the stopped runs (page limit)
    d["goal_text"] = goal_head + (" (named above)." if stopped else ".")
    d["goal_conclusion"] = goal_head + (" (named in @sec-runs)." if stopped else ".")
    d["train_vs_eval"] = train_vs_eval(runs)
    d["kernels_text"] = kernels_text(runs)
    d["randomized"] = randomized_data(cells)
    d["goal900"] = goal900_sentences(cells)
    d["conclusion"] = (  # the pairwise comparisons stay in the body (page limit)
        [d["goal_conclusion"]]
        + goal900_sentences(cells, scale=False)
        + [t for t in d["eval_text"] if "is noisy" not in t][:1]
        + d["randomized"]["summary"]
    )
    d["study"] = study_spec_data()
    d["r900"] = r900_data(runs, d["goal900"], d["study"].get("counts", {}))
    # the study's runs differ from their baseline in one setting each: its own table shows it
    d["hp"] = hp_table(runs, image=True)
    d["env_settings"] = env_table(runs, DEFAULTS)
    d["n_evaluated"] = sum(1 for r in runs if carracing_evals(r))
    return d


EXPERIMENTS = ROOT / "experiments"
R900_SPEC = ROOT / "experiments" / "part1_900.toml"
R900_LEVERS_SPEC = ROOT / "experiments" / "part1_900_levers.toml"


def lever_runs_txt(
    base: list[Run], spec: Path | None = None, kind: str = "static", recipe: str = "the recipe"
) -> dict[str, str]:
    """What a levers campaign (``spec``, by default R900_LEVERS_SPEC) has measured, factor ->
    one text: its runs not started in one entry; its complete tested runs pooled in one
    comparison of their 100 test tracks of ``kind`` against the recipe's completed seeds
    (``base``, named ``recipe``) by compare(), with their inexact resumes named; every other
    run on its own (a stopped run tested as it stopped compared alone, labelled so); {} when
    the spec cannot be read."""
    from dqnlib.campaign import parse_spec

    try:
        c = parse_spec(R900_LEVERS_SPEC if spec is None else spec, results=RESULTS)
    except (OSError, ValueError):
        return {}
    have = {r.path.name: r for r in discover("carracing") if r.campaign == c.name}
    gb = [e[kind]["returns"] for r in base for e in [r.evals.get("eval_200.json")] if e]
    where = f"on the 100 {'random-colour' if kind == 'randomized' else 'static'} test tracks"
    parts: dict[str, list[str]] = {}  # factor -> its texts, and where a group's text goes
    planned: dict[str, list[str]] = {}  # factor -> its runs not started: one entry
    pooled: dict[str, list[tuple[str, list, str]]] = {}  # its complete tested runs: one test
    last: dict[str, str] = {}  # factor -> the name of its previous run
    for spec_run in (r for r in c.runs if r.factor):
        f, r = spec_run.factor, have.get(spec_run.name)
        cell = spec_run.name[: spec_run.name.rindex("-")]
        same = last.get(f, "").rsplit("-", 1)[0] == cell  # the cell of the run named before
        name = code(spec_run.name[len(cell) :] if same else spec_run.name)  # then by its seed
        last[f] = spec_run.name
        ev = r.evals.get("eval_200.json") if r else None
        if r is None or (r.completed and ev is not None and gb):
            group, slot = (planned, PLANNED) if r is None else (pooled, POOLED)
            if f not in group:
                parts.setdefault(f, []).append(slot)
            item = spec_run.name if r is None else (
                spec_run.name, ev[kind]["returns"], inexact_resumes_txt(r, brief=True))  # fmt: skip
            group.setdefault(f, []).append(item)
            continue
        if not r.completed and not (ev and gb):  # the share only: the steps are in the tables
            txt = f"{name} {budget_txt(r).split(': ', 1)[1]}, " + (
                "tested as it stopped" if ev else "not tested"
            )
        elif not r.completed:  # tested as it stopped: its numbers, labelled so
            txt = compare(f"{name} ({budget_txt(r)}, tested as it stopped)",
                          [ev[kind]["returns"]], recipe, gb, where).rstrip(".")  # fmt: skip
        elif ev is None:
            txt = f"{name} trained, not tested yet"
        else:
            txt = f"{name} tested, no finished recipe seed to compare with"
        inexact = inexact_resumes_txt(r, brief=True) if r.completed else ""
        if inexact:  # a stopped run's are in budget_txt
            txt += f" ({inexact})"
        parts.setdefault(f, []).append(txt)

    def names_txt(names: list[str]) -> str:  # the later ones by their seed: "`x-s0`, `-s1`"
        return ", ".join(code(n) for n in names[:1] + [n[n.rindex("-") :] for n in names[1:]])

    def slot_txt(f: str, t: str) -> str:
        if t is PLANNED:
            return names_txt(planned[f]) + " planned, not started"
        if t is not POOLED:
            return t
        runs = pooled[f]
        txt = compare(names_txt([n for n, _, _ in runs]), [g for _, g, _ in runs],
                      recipe, gb, where).rstrip(".")  # fmt: skip
        inexact = [(n[n.rindex("-") + 1 :], x) for n, _, x in runs if x]
        if inexact:  # by seed where several are pooled
            txt += " (" + "; ".join(x if len(runs) == 1 else f"{s} {x}" for s, x in inexact) + ")"
        return txt

    return {f: f"{code(c.name)}: " + "; ".join(slot_txt(f, t) for t in ts)
            for f, ts in parts.items()}  # fmt: skip


R900_RGB_SPEC = ROOT / "experiments" / "part1_900_rgb.toml"
COLOUR_CONTRAST = "colour_contrast_900.json"
"""experiments/colour_contrast.py's output under RESULTS/carracing/ (read at call time, so that
``--committed`` reads the committed file): each random-colour test track's road contrast."""


def stopped_brief(run: Run) -> str:
    """A stopped, tested run's label in a table cell: its share of the budget and how many of
    its resumes were inexact (inexact_resumes_txt names them)."""
    n = len(inexact_resumes(run.meta))
    return (f"stopped at {budget_share(run):.0%}"
            + (f", {n} inexact resume{'s' * (n > 1)}" if n else "")
            + ", tested as it stopped")  # fmt: skip


def _mean_of(rows: list[dict], key: str) -> str:
    """The mean of ``key`` over colour_contrast rows (one per run), formatted."""
    return fmt(float(np.mean([r[key] for r in rows])))


def rgb_lever_txt(car: list[Run]) -> str:
    """The RGB-frame lever (R900_RGB_SPEC: part1_900's random-colour runs with
    ``grayscale = false``): its tested runs against part1_900's complete random-colour seeds on
    the 100 random-colour test tracks (a stopped run labelled so), its seeds not started, and
    the split of the returns by the road's gray contrast (COLOUR_CONTRAST, where it has the
    runs)."""
    from dqnlib.campaign import parse_spec

    try:
        c = parse_spec(R900_RGB_SPEC, results=RESULTS)
    except (OSError, ValueError):
        return "not measured: its spec cannot be read"
    mains = {r.name for r in c.runs if r.group == "main"}  # its levers have their own rows
    have = {r.path.name: r for r in car if r.campaign == c.name and r.path.name in mains}
    base = [r for r in car if r.campaign == "part1_900" and r.completed and r.env.get("randomize")]
    gb = [e["randomized"]["returns"] for r in base for e in [r.evals.get("eval_200.json")] if e]
    tested = [r for r in have.values() if "randomized" in (r.evals.get("eval_200.json") or {})]
    parts = []
    if tested and gb:
        done = [r for r in tested if r.completed]
        for group in ([done] if done else []) + [[r] for r in tested if not r.completed]:
            names = ", ".join(code(r.path.name) for r in group)
            label = "" if group[0].completed else f" ({stopped_brief(group[0])})"
            ga = [r.evals["eval_200.json"]["randomized"]["returns"] for r in group]
            parts.append(compare(f"{names}{label}", ga, "the gray recipe", gb,
                                 "on the 100 random-colour test tracks").rstrip("."))  # fmt: skip
    elif tested:
        parts.append(", ".join(code(r.path.name) for r in tested) + " tested, no complete gray "
                     "random-colour seed to compare with")  # fmt: skip
    cc = load(RESULTS / "carracing" / COLOUR_CONTRAST)
    if isinstance(cc, dict) and tested:
        rows = cc.get("runs", {})
        mine = [rows.get(r.name) for r in tested]
        gray = [rows.get(r.name) for r in base]
        if all(mine) and all(gray) and gray:
            parts.append(
                f"on the {cc['low_contrast_tracks']} tracks whose road lies within "
                f"{fmt(cc['low_contrast_below'])} gray levels of the field "
                f"(`experiments/colour_contrast.py`) {_mean_of(mine, 'mean_low_contrast')} vs "
                f"{_mean_of(gray, 'mean_low_contrast')}, on the other "
                f"{cc['tracks'] - cc['low_contrast_tracks']} {_mean_of(mine, 'mean_rest')} vs "
                f"{_mean_of(gray, 'mean_rest')}"
            )
    planned = [r.name for r in c.runs if r.name in mains and r.name not in have]
    if planned:
        parts.append(", ".join(code(n) for n in planned) + " planned, not started")
    return f"{code(c.name)}: " + "; ".join(parts) if parts else "not measured"


PLANNED, POOLED = "<planned>", "<pooled>"
"""lever_runs_txt's places of a factor's grouped runs among its texts (compared by identity)."""


def r900_data(runs: list[Run], goal900: list[str], study: dict[str, list[int]]) -> dict:
    """Issue 13's section: the recipe as its spec sets it, the goal sentences, and one table
    row per lever of the issue with what of it is measured, each status read from the
    committed runs and the specs (which runs use the setting; ``study``: factor -> [runs
    planned, runs done], from study_spec_data)."""
    from dqnlib.campaign import parse_spec, run_state

    try:
        c = parse_spec(R900_SPEC, results=RESULTS)
    except (OSError, ValueError) as e:
        return {"text": [esc(f"{R900_SPEC.name} could not be read: {e}")], "levers": None}
    main = next(r for r in c.runs if r.group == "main")
    dq, env = main.dqn, main.env
    rep = int(env.get("action_repeat", 4))
    own = [r for r in c.runs if c.trains(r)]
    closed = [r.name for r in own if r.name in c.closed and run_state(c, r)[0] == "done"]
    done = sum(run_state(c, r)[0] == "done" for r in own) - len(closed)
    v = c.validation or {}
    text = [
        f"The 900 recipe ({code('experiments/part1_900.toml')}) trains "
        f"{METHOD_NAMES[main.method]} in {main.mode} mode through {code(env.get('action_set'))} "
        f"for {main.steps:,} agent steps ({main.steps * rep:,} env frames at action repeat "
        f"{rep}) with a {dq.get('buffer_size', 0):,}-transition replay, $epsilon$ decayed over "
        f"{dq.get('eps_decay_steps', 0):,} steps and {v.get('tracks', '?')} validation tracks "
        f"every {v.get('every', 0):,} steps, and tests on {max(c.test_per_kind)} + "
        f"{max(c.test_per_kind)} tracks; seeds {', '.join(map(str, sorted({r.seed for r in own})))}"
        f", each also trained with random colours. {done} of its {len(own)} runs "
        f"{'is' if done == 1 else 'are'} done"
        + "".join(f"; {code(n)} is closed before its budget ({esc(c.closed[n])})" for n in closed)
        + " (@fig:curves, @tab:eval).",
        *goal900,
    ]
    car = [r for r in runs if r.part == "carracing"]

    def users(pred) -> str:
        names = [r.name for r in car if pred(r)]
        if not names:
            return "not measured: no committed run uses it"
        return f"used by {len(names)} run{'s' if len(names) > 1 else ''} (" + ", ".join(
            code(n) for n in names[:3]) + (", ..." if len(names) > 3 else "") + "), not compared"  # fmt: skip

    def factor(*names: str) -> str:
        have = [(f, study[f]) for f in names if f in study]
        if not have:
            return "not a study factor"
        return "factor of the hyperparameter study (discrete baseline): " + "; ".join(
            f"{f} {k} of {n} runs done" for f, (n, k) in have)  # fmt: skip

    def dqn(r: Run, key: str, default):
        return r.dqn.get(key, default)

    base = [r for r in car if r.campaign == c.name and r.completed and not r.env.get("randomize")
            and r.path.name.startswith(f"{main.method}-{main.mode}-")]  # fmt: skip

    levers = lever_runs_txt(base)
    # the levers tried on the random-colour RGB recipe: against its completed seeds
    rgb_base = [r for r in recipe_runs("part1_900_rgb", "double-continuous-s") if r.completed]
    rgb_levers = lever_runs_txt(rgb_base, R900_RGB_SPEC, "randomized", "the RGB recipe")

    def lever(factor_name: str, pred) -> str:
        own = levers.get(factor_name, "")
        used = users(pred)
        if own and used.startswith("not measured"):
            return own
        return used + (f"; {own}" if own else "")

    from gymnasium.envs.box2d.car_racing import FPS

    pilot = action_set_pilot_900()
    rows = [
        ["action set (full gas)", "`action_set`",
         "in the recipe (race8), chosen by the action-set pilot's scripted driver"
         + (" (race8 ranked first)" if "ranks `race8` first" in pilot else "")],
        ["6x training, 2x replay, longer ε decay", "spec `steps`, `[dqn]`",
         "in the recipe, changed together: measured as a whole against part1 (the evaluation "
         "table), not one by one"],
        ["early stop after negative rewards", "`early_stop_patience`",
         f"in every run (training only, patience {env.get('early_stop_patience')}); "
         "never switched off, so not measured"],
        ["stop on a tile left behind (ours)", "`tile_skip_stop`",
         lever("tile_skip", lambda r: bool(r.env.get("tile_skip_stop")))
         + (f"; on the RGB recipe, {rgb_levers['tile_skip']}" if "tile_skip" in rgb_levers
            else "")],
        ["skip the zoom-in", "not built",
         f"the zoom ({FPS} frames) is visual only, the car drives from frame 0; skipping "
         "those decisions costs driving time, and the test episodes run out of time (above)"],
        ["crop the indicator bar", "`crop_bar`",
         lever("crop_bar", lambda r: bool(r.env.get("crop_bar")))],
        ["RGB frames, not gray (ours; random colours)", "`grayscale`", rgb_lever_txt(car)],
        ["frame stack, action repeat", "`frame_stack`, `action_repeat`",
         factor("frame_stack", "action_repeat")],
        ["network depth/width", "`conv`, `hidden`", factor("network")],
        ["dropout", "`dropout`", lever("dropout", lambda r: (dqn(r, "dropout", 0) or 0) > 0)],
        ["replay size", "`buffer_size`", factor("buffer_size")],
        ["batch size", "`batch_size`",
         "; ".join(t for t in (factor("batch_size"), levers.get("batch_size", "")) if t)],
        ["target update", "`target_update`, `tau`",
         factor("target_update") + "; Polyak (`tau` < 1): "
         + users(lambda r: (dqn(r, "tau", 1.0) or 1.0) < 1)],
        ["learning-rate schedule", "`lr_end`, `lr_decay_steps`",
         lever("lr_decay", lambda r: dqn(r, "lr_end", None) is not None)],
        ["gradient steps per decision", "`gradient_steps`",
         lever("gradient_steps", lambda r: (dqn(r, "gradient_steps", 1) or 1) > 1)],
        ["n-step returns (an extra)", "`n_step`",
         lever("n_step", lambda r: (dqn(r, "n_step", 1) or 1) > 1)],
        ["prioritized replay (an extra)", "`per_alpha`, `per_beta`",
         lever("per", lambda r: (dqn(r, "per_alpha", 0) or 0) > 0)],
    ]  # fmt: skip
    rows = [[a, b.replace("`", ""), t.replace("`", "")] for a, b, t in rows]  # plain cells
    text.append("@tab:levers lists the issue's levers and what of each is measured.")
    return {"text": text, "levers": {"header": ["lever", "in dqnlib", "status"], "rows": rows}}


GOAL900 = {"static": 900.0, "randomized": 800.0}
"""Issue 13's goals: the mean over 100 unseen tracks of each colour kind."""


GOAL900_ADOPTED = {
    "static": ("part1_900_levers", "tile_skip=true-double-continuous-s", "`tile_skip`",
               "lap_analysis_tile_skip.json", "its seed 0's validation and test scores"),
    "randomized": ("part1_900_rgb", "double-continuous-s", "RGB-frame", "lap_analysis_rgb.json",
                   "its stopped seed 0's test score"),
}  # fmt: skip
"""Per colour kind, the recipe adopted for issue 13's goal in place of part1_900's: (its
campaign, its run names up to the seed, the lever that makes it, the lap analysis of its
test episodes under results/carracing/ or None, what it was adopted on). tile_skip was
adopted in session 24, when its seed 0 led the recipe's seeds both on validation and on the
100 static test tracks; its seeds 1 and 2 are trained only after that choice. The RGB-frame recipe was adopted for random
colours in session 26, when its seed 0 (stopped at 93 % of its budget) led part1_900's
random-colour seed 1 on the 100 random-colour test tracks (the lever table's row). Until one
of a recipe's runs is complete and tested, the goal sentence reads part1_900's runs as before
and names the adopted recipe's stopped tested runs after them (adopted_stopped_txt)."""


GOAL900_MORE_SEEDS = {
    "static": "raised from 3 when seeds 0-2 left it open, before seeds 3 and 4 trained",
    "randomized": "seed 3 in place of the closed seed 0, planned before seeds 1 and 2 were "
                  "tested",
}  # fmt: skip
"""Per colour kind, why the adopted recipe plans more seeds than the issue's 3 (``{n}``: the
count its spec plans, closed seeds left out), said after the goal's verdict while the spec
plans more than 3, closed ones included (more_seeds_txt)."""


def more_seeds_txt(kind: str, n_planned: int, n_done: int) -> str:
    """GOAL900_MORE_SEEDS' reason after the verdict: in brackets after 'only k of its n planned
    seeds are done', or once all are done as '; n seeds, <reason>'."""
    why = GOAL900_MORE_SEEDS[kind].format(n=n_planned)
    return f"; {n_planned} seeds, {why}" if n_done >= n_planned else f" ({why})"


def adopted_stopped_txt(runs: list[Run], kind: str, lever: str) -> str:
    """The adopted recipe's runs that stopped before their budget but were tested: each one's
    score on the 100 test tracks of ``kind``, labelled a stopped run's ('' when none)."""
    parts = []
    for r in runs:
        ev = r.evals.get("eval_200.json") or {}
        if r.completed or kind not in ev:
            continue
        one = estimate([ev[kind]["returns"]])
        parts.append(f"seed {r.seed} (stopped at {budget_share(r):.0%}) {ci_txt(one)} "
                     f"(n = {len(ev[kind]['returns'])} tracks)")  # fmt: skip
    if not parts:
        return ""
    return (f"; the adopted {lever} recipe (`{runs[0].campaign}`), no seed complete yet, "
            "scores as stopped: " + ", ".join(parts))  # fmt: skip


def recipe_runs(campaign: str, prefix: str) -> list[Run]:
    """The committed runs ``<campaign>/<prefix><seed>`` (the seeds of one recipe)."""
    return [r for r in discover("carracing") if r.campaign == campaign
            and r.path.name.startswith(prefix) and r.path.name[len(prefix):].isdigit()]  # fmt: skip


def goal900_verdict(
    kind: str,
    subject: str,
    g: list[list[float]],
    est,
    n_done: int,
    brief: bool = False,
    n_planned: int = 3,
) -> str:
    """One goal's clause: ``subject``'s pooled score over seeds x tracks (``g``, with its
    bootstrap estimate ``est``), the per-seed means, and the verdict: met only with the whole
    interval at or above the goal and every planned seed done (``n_planned``, the count fixed
    in advance: at least the issue's 3), 'above it so far' with fewer seeds. ``brief`` (the
    conclusion): without the per-seed means. Where the interval's low end rounds to the goal,
    the verdict gives it to one decimal (a low end of 899.6 prints as 900 but misses)."""
    goal = GOAL900[kind]
    m, lo, hi = est
    n_planned = max(3, n_planned)
    verdict = (
        ("met" if n_done >= n_planned else "above it so far") if lo >= goal
        else "not settled (the interval straddles it)" if hi >= goal else "missed"
    )  # fmt: skip
    if fmt(lo) == fmt(goal) and lo >= goal:
        verdict += f", narrowly (the interval's low end is {lo:.1f})"
    elif fmt(lo) == fmt(goal) and hi >= goal:
        verdict = f"not settled (the interval straddles it: its low end is {lo:.1f})"
    seeds = "" if brief else "; per seed " + ", ".join(fmt(float(np.mean(x))) for x in g)
    colours = "random-colour" if kind == "randomized" else "static-colour"
    return (
        f"Issue 13's {colours} goal ({fmt(goal)} on 100 unseen {colours} tracks): {subject} "
        f"scores {ci_txt(est)} ({n_txt(g)}{seeds}): {verdict}"
        + (""
           if n_done >= n_planned
           else f"; only {n_done} of its {n_planned} "
                f"{'planned ' if n_planned > 3 else ''}seeds "
                f"{'is' if n_done == 1 else 'are'} done")
    )  # fmt: skip


def spec_seeds(spec: Path, prefix: str, closed: bool = False) -> int:
    """How many seeds the campaign spec ``spec`` plans for the runs named ``<prefix><seed>``
    (0 when the spec cannot be read): the count a goal's verdict waits for. A run the spec
    closes (``[closed]``: stopped for good before its budget) can never complete, so it
    counts only with ``closed``; a seed planned in its place counts."""
    from dqnlib.campaign import parse_spec

    try:
        c = parse_spec(spec, results=RESULTS)
    except (OSError, ValueError):
        return 0
    return sum(
        r.name.startswith(prefix)
        and r.name[len(prefix) :].isdigit()
        and (closed or r.name not in c.closed)
        for r in c.runs
    )


def goal900_sentences(
    cells: dict[str, list[Run]],
    scale: bool = True,
    adopted: dict | None = None,
    ref: str = " (@sec-900)",
) -> list[str]:
    """Issue 13's goals against the part1_900 campaign's completed runs: per colour kind the
    pooled mean over seeds x 100 test tracks with its two-level bootstrap CI, the per-seed
    means, and whether the goal is met (goal900_verdict). Where a recipe is adopted for the
    kind (``adopted``, by default GOAL900_ADOPTED) and one of its runs is complete and tested,
    the sentence is that recipe's, part1_900's score given after it. With ``scale`` off (the
    conclusion) a sentence is the verdict alone and points to @sec-900 for the caveats (resumes,
    stopped seeds) and the scale, ``ref`` (the README: none)."""
    adopted = GOAL900_ADOPTED if adopted is None else adopted
    out = []
    for members in cells.values():
        done = [r for r in members if r.campaign == "part1_900" and r.completed]
        if not done:
            out += goal900_stopped(members)
            continue
        randomized = bool(done[0].env.get("randomize"))
        kind = "randomized" if randomized else "static"
        evs = [e for r in done for e in [r.evals.get("eval_200.json")] if e and kind in e]
        if not evs:
            continue
        g = [e[kind]["returns"] for e in evs]
        # the evaluation table's interval (@tab:eval): the draws follow the data
        base = estimate(g)
        subject = f"`part1_900` trained {'with' if randomized else 'without'} random colours"
        # the conclusion (``scale`` off) gives the verdicts; their caveats stay in @sec-900
        text = goal900_verdict(kind, subject, g, base, len(done), brief=not scale) + (
            goal900_caveats(members, done, kind) if scale else ""
        )
        lap = None
        if kind in adopted:
            campaign, prefix, lever, lap_file, basis = adopted[kind]
            a_members = recipe_runs(campaign, prefix)
            a_done = [r for r in a_members if r.completed]
            a_evs = [e for r in a_done for e in [r.evals.get("eval_200.json")] if e and kind in e]
            if a_evs:
                ga = [e[kind]["returns"] for e in a_evs]
                subject = (f"the recipe with the {lever} lever (`{campaign}`, adopted on "
                           f"{basis})" if scale
                           else f"the {lever} recipe (`{campaign}`)")  # fmt: skip
                n_planned = spec_seeds(EXPERIMENTS / f"{campaign}.toml", prefix)
                n_all = spec_seeds(EXPERIMENTS / f"{campaign}.toml", prefix, closed=True)
                text = (
                    goal900_verdict(kind, subject, ga, estimate(ga),
                                    len(a_done), brief=not scale, n_planned=n_planned)
                    + (more_seeds_txt(kind, n_planned, len(a_done))
                       if scale and n_all > 3 and kind in GOAL900_MORE_SEEDS else "")
                    + (goal900_caveats(a_members, a_done, kind, campaign) if scale else "")
                    + (f"; `part1_900` scores {ci_txt(base)} ({n_txt(g)})" if scale else "")
                )  # fmt: skip
                done, evs, lap = a_done, a_evs, lap_file
            else:
                text += adopted_stopped_txt(a_members, kind, lever)
                lap = lap_file  # its replay names the runs it holds, stopped ones labelled
        out.append(text + "." + (goal900_scale(done, evs, kind, lap) if scale else ref))
    return out


def goal900_caveats(
    members: list[Run], done: list[Run], kind: str, campaign: str = "part1_900"
) -> str:
    """What the goal's number leaves out or rests on: each completed seed's inexact resumes,
    and each stopped seed of ``campaign`` among ``members`` that was tested (left out of the
    number, its own score given as a stopped run's, as goal900_stopped does)."""
    text = "".join(
        f"; seed {r.seed} {inexact_resumes_txt(r)}" for r in done if inexact_resumes_txt(r)
    )
    for r in members:
        ev = r.evals.get("eval_200.json") or {}
        if r.campaign != campaign or r.completed or kind not in ev:
            continue
        one = estimate([ev[kind]["returns"]])
        text += (
            f"; seed {r.seed}, stopped at {r.steps:,} of {r.budget:,} steps, is left out "
            f"(it scores {ci_txt(one)} as it stopped)"
        )
    return text


def goal900_stopped(members: list[Run]) -> list[str]:
    """A goal's sentence where no run of the recipe completed its budget but a stopped one was
    evaluated: its score, labelled as a stopped single run, never as the goal's measurement."""
    out = []
    for r in members:
        ev = r.evals.get("eval_200.json") or {}
        randomized = bool(r.env.get("randomize"))
        kind = "randomized" if randomized else "static"
        if r.campaign != "part1_900" or r.completed or kind not in ev:
            continue
        g = [ev[kind]["returns"]]
        colours = "random-colour" if randomized else "static-colour"
        out.append(
            f"Issue 13's {colours} goal ({fmt(GOAL900[kind])} on 100 unseen {colours} tracks): "
            f"no run of `part1_900` trained {'with' if randomized else 'without'} random "
            f"colours has completed its budget. `{r.name}`, stopped at {r.steps:,} of "
            f"{r.budget:,} steps, scores {ci_txt(estimate(g))} on "
            f"them ({n_txt(g)}): a shorter training than the recipe's, not the goal's measurement."
        )
    return out


LAP_ANALYSIS = "lap_analysis_900.json"
"""experiments/lap_analysis.py's output under RESULTS/carracing/ (read at call time, as
COLOUR_CONTRAST): why the 900 runs' test episodes time out."""


def lap_kinds(data: dict) -> tuple[list[dict], dict[str, list[dict]]]:
    """A lap analysis's replayed episodes, and them grouped by the kind of their end."""
    eps = [e for r in data["runs"] for e in r["episodes"]]
    kinds = {k: [e for e in eps if e["kind"] == k]
             for k in ("finished", "off playfield", "left tiles", "slow", "other")}  # fmt: skip
    return eps, kinds


def recipe_seeds_txt(runs: list[str]) -> str:
    """Run names ``<campaign>/<prefix><seed>`` of one recipe as its seeds, else the names.

    >>> recipe_seeds_txt(["c/x-s0", "c/x-s1", "c/x-s2"])
    "the adopted recipe's seeds 0, 1 and 2"
    >>> recipe_seeds_txt(["c/x-s1"])
    "the adopted recipe's seed 1"
    >>> recipe_seeds_txt(["c/x-s0", "d/y-s1"])
    '`c/x-s0`, `d/y-s1`'
    """
    parts = [re.fullmatch(r"(.+-s)(\d+)", r) for r in runs]
    if not all(parts) or len({m[1] for m in parts}) != 1:
        return ", ".join(code(r) for r in runs)
    seeds = [m[2] for m in parts]
    listed = seeds[0] if len(seeds) == 1 else ", ".join(seeds[:-1]) + " and " + seeds[-1]
    return f"the adopted recipe's seed{'s' if len(seeds) > 1 else ''} {listed}"


def lap_kinds_txt(kinds: dict[str, list[dict]]) -> str:
    """The kinds of end of replayed episodes (lap_kinds), as one clause."""
    off, other = len(kinds["off playfield"]), len(kinds["other"])
    return (f"{len(kinds['finished'])} finished with every tile, {len(kinds['left tiles'])} "
            f"left tiles behind, {len(kinds['slow'])} never came round in time"
            + (f", {off} left the playfield" if off else "")
            + (f", {other} came round with every tile yet ran on" if other else ""))  # fmt: skip


def tile0_txt(at_reset: int, n: int) -> str:
    """Why a lap that misses a tile runs on: the resets that leave tile 0 visited."""
    return (
        f"{at_reset} of the {n} resets leave tile 0 visited, so CarRacing-v3's 95 % lap "
        "check never fires (Gymnasium issue #1269) and a lap that misses a tile drives on "
        "to the limit, which the `tile_skip` lever (@tab:levers) answers in training."
    )


def lap_analysis_brief(file: str, kind: str = "static") -> str:
    """The kinds of end in the adopted recipe's lap analysis (results/carracing/<file>), in
    one sentence after lap_analysis_txt's (static colours) or on its own (random colours, a
    run stopped before its budget labelled so); '' when the file is missing."""
    data = load(RESULTS / "carracing" / file)
    if not isinstance(data, dict) or not data.get("runs"):
        return ""
    eps, kinds = lap_kinds(data)
    names = recipe_seeds_txt([r["run"] for r in data["runs"]])
    if kind == "static":
        lead = f" Replayed the same way, the {len(eps)} test episodes of {names}: "
    else:
        runs = {f"{r.campaign}/{r.path.name}": r for r in discover("carracing")}
        stopped = [runs[x["run"]] for x in data["runs"]
                   if x["run"] in runs and not runs[x["run"]].completed]  # fmt: skip
        label = ", ".join((f"seed {r.seed} " if len(data["runs"]) > 1 else "")
                          + f"stopped at {budget_share(r):.0%}" for r in stopped)  # fmt: skip
        label = f" ({label})" if label else ""
        lead = (f" {code('experiments/lap_analysis.py')} replays the {len(eps)} random-colour "
                f"test episodes of {names}{label}: ")  # fmt: skip
    return lead + lap_kinds_txt(kinds) + "."


def lap_analysis_txt(brief: bool = False) -> str:
    """What experiments/lap_analysis.py found in the replayed static test episodes: how many
    finished, left tiles behind on their first pass, or never came round, and how many resets
    left tile 0 visited (which keeps CarRacing-v3's 95 % lap check from ever firing). ``brief``
    (where the adopted recipe's replay follows): the counts alone, without the agreement with
    the test's returns and the first-pass details."""
    data = load(RESULTS / "carracing" / LAP_ANALYSIS)
    if not isinstance(data, dict) or not data.get("runs"):
        return ""
    rs = data["runs"]
    eps, kinds = lap_kinds(data)
    left = kinds["left tiles"]
    at_reset = sum(0 in e["visited_at_reset"] for e in eps)
    off = len(kinds["off playfield"])
    if brief:
        camps = ", ".join(code(c) for c in sorted({r["run"].split("/")[0] for r in rs}))
        return (
            f" {code('experiments/lap_analysis.py')} replays the {len(eps)} static test "
            f"episodes of {camps}: {lap_kinds_txt(kinds)}; {tile0_txt(at_reset, len(eps))}"
        )
    cover = np.median([e["first_pass_tiles"] for e in left]) if left else None
    run = np.median([e["longest_missed_run"] for e in left]) if left else None
    names = ", ".join(code(r["run"]) for r in rs)
    same = sum(r.get("returns_equal_to_eval_200", 0) for r in rs)
    replay = np.mean([e["return"] for e in eps])
    test = np.mean([r["eval_200_mean"] for r in rs])
    agree = (
        "every return equal to its test's"
        if same == len(eps)
        else f"{same} of {len(eps)} returns equal to the test's, mean {fmt(replay)} against "
        f"{fmt(test)}"
    )
    out = (
        f" {code('experiments/lap_analysis.py')} replays the {len(eps)} static test "
        f"episodes of {names} ({agree}) and follows the tiles: "
        f"{len(kinds['finished'])} finished with every tile, {len(left)} came round having "
        "left tiles behind"
    )
    if left:
        out += (
            f" (median {pct(cover)} of the tiles at the first pass, the longest run of "
            f"missed tiles {fmt(run)} tiles in the median)"
        )
    out += (f", {len(kinds['slow'])} never came round in time"
            + (f", {off} left the playfield" if off else "")
            + (f" and {len(kinds['other'])} came round with every tile yet ran on"
               if kinds["other"] else "")
            + f". {tile0_txt(at_reset, len(eps))}")  # fmt: skip
    return out


def goal900_scale(done: list[Run], evs: list[dict], kind: str, lap: str | None = None) -> str:
    """What limits the 900 runs' score: how many test episodes ended before the 1000-frame
    limit, (standard colours) the lap analyses (part1_900's, then ``lap``, the adopted
    recipe's file), and the action-set pilot's scripted driver through the runs' action set,
    for scale."""
    lengths = [x for e in evs for x in e[kind].get("lengths", [])]
    limit = 1000 / max(1, int(done[0].env.get("action_repeat", 4)))  # decisions per episode
    text = ""
    if lengths:
        early = sum(x < limit for x in lengths)
        text += (f" {early} of its {len(lengths)} test episodes end before the 1000-frame "
                 "limit (a finished lap, or the car off the playfield); the others run out of "
                 "time.")  # fmt: skip
        if kind == "static":
            text += lap_analysis_txt(brief=bool(lap)) + (lap_analysis_brief(lap) if lap else "")
        elif lap:
            text += lap_analysis_brief(lap, kind)
    pilot = load(RESULTS / "carracing" / "action_set_pilot_900.json")
    aset = done[0].env.get("action_set")
    if kind == "static" and isinstance(pilot, dict) and aset:
        b = pilot.get("summary", {}).get("shared", {}).get(aset)
        ref = pilot.get("summary", {}).get("per_set", {}).get("exact_continuous")
        if b:
            text += (f" For scale, the pilot's scripted driver (privileged state, no learning, "
                     f"{b['tracks']} other tracks) scores {ci_txt((b['mean_return'], *b['ci95']))}"
                     f" through `{aset}`"
                     + (f" and {fmt(ref['mean_return'], 0)} with the exact continuous command"
                        if ref else "")
                     + ": a scale, not a bound.")  # fmt: skip
    return text


def best_cell(cells: dict[str, list[Run]]):
    """The cell with the highest mean on the largest test set available to all cells."""
    proto = "large" if any(eval_groups(m, "large", "best") for m in cells.values()) else "brief"
    scored = {c: eval_groups(m, proto, "best") for c, m in cells.items()}
    scored = {c: g for c, g in scored.items() if g}
    if not scored:
        return None, proto, {}
    best = max(scored, key=lambda c: np.mean([np.mean(g) for g in scored[c]]))
    return best, proto, scored


PROTO_TXT = {
    "brief": "the brief's 10 scenarios",
    "large": "the larger test set (standard and random colours pooled)",
}


def common(ma: list[Run], mb: list[Run]):
    """The largest test set both cells were evaluated on: (protocol, groups a, groups b)."""
    for proto in ("large", "brief"):
        ga, gb = eval_groups(ma, proto, "best"), eval_groups(mb, proto, "best")
        if ga and gb:
            return proto, ga, gb
    return None, [], []


def eval_sentences(cells: dict[str, list[Run]]) -> list[str]:
    # the headline among the campaign's cells (standard-colour training, one recipe and
    # budget) where there are any; the random-colour retraining has its own section
    camp = {c: m for c, m in cells.items() if m[0].campaign and not is_study(m[0])
            and not m[0].env.get("randomize")}  # fmt: skip
    best, proto, scored = best_cell(camp or cells)
    if best is None:
        return ["No run has an evaluation yet."]
    among = f"among the {len(camp)} standard-colour cells of the campaigns, " if camp else ""
    tracks = (
        "the brief's 10 scenarios"
        if proto == "brief"
        else "the larger test set (standard and random colours pooled)"
    )
    out = []
    est = estimate(scored[best])
    stopped = [r for r in cells[best] if not r.completed]
    label = (f" ({len(stopped)} of {len(cells[best])} run(s) stopped before the budget: "
             + ", ".join(code(r.name) for r in stopped) + ")") if stopped else ""  # fmt: skip
    out.append(
        f"On {tracks}, {among}the highest mean return is that of *{esc(best)}*{label}: {ci_txt(est)} (95 % bootstrap CI, {n_txt(scored[best])})."
    )
    # pairwise differences on equal terms: @tab:methods (method_table)
    # the 10-scenario numbers are noisy: say how wide their intervals are
    widths = []
    for m in cells.values():
        g = eval_groups(m, "brief", "best")
        if g:
            e = estimate(g)
            widths.append(e[2] - e[1])
    if widths:
        out.append(
            f"The brief's 10-scenario evaluation is noisy: its 95 % intervals are {fmt(min(widths))} to {fmt(max(widths))} points wide "
            f"(up to {max(len(m) for m in cells.values())} seed(s) per cell), "
            "so differences of that size between two runs are not evidence; "
            + (
                "the larger test sets (@tab:eval) narrow them."
                if proto == "large"
                else "a larger test set is needed to rank the methods."
            )
        )
    return out


def method_pairs(cells: dict[str, list[Run]]) -> list[tuple[str, str, str, list, list]]:
    """The comparisons on equal terms: within one campaign (one recipe, one budget), the
    methods of one control mode and training colours pairwise, then each method's two modes.
    Returns (context, a, b, runs of a, runs of b)."""
    by_ctx: dict[tuple, dict[str, list[Run]]] = {}
    by_mc: dict[tuple, dict[str, list[Run]]] = {}
    for m in cells.values():
        camp = m[0].campaign
        if not camp:  # a single run outside a campaign has no equal-terms partner
            continue
        ctx = (camp, f"{control_of(m[0])}, {colours_of(m[0])}")
        by_ctx.setdefault(ctx, {})[METHOD_NAMES[m[0].method]] = m
        mc = (camp, f"{METHOD_NAMES[m[0].method]}, {colours_of(m[0])}")
        by_mc.setdefault(mc, {})[control_of(m[0])] = m
    out = []
    order = list(METHOD_NAMES.values())
    by_ctx = {k: dict(sorted(v.items(), key=lambda kv: order.index(kv[0])))
              for k, v in by_ctx.items()}  # fmt: skip
    for groups in (by_ctx, by_mc):
        for (camp, ctx), ms in groups.items():
            names = list(ms)
            for i, a in enumerate(names):
                out += [(f"{camp}: {ctx}", a, b, ms[a], ms[b]) for b in names[i + 1 :]]
    return out


def method_table(cells: dict[str, list[Run]]) -> dict | None:
    """Each pair of method_pairs on the largest test set both have: means, the difference
    with its 95 % bootstrap CI (seeds, then tracks), and the verdict that CI allows."""
    rows = []
    for ctx, a, b, ma, mb in method_pairs(cells):
        pr, ga, gb = common(ma, mb)
        if not pr:
            continue
        xa, xb, lo, hi = difference(a, ga, b, gb, f"in {ctx} mode, on {PROTO_TXT[pr]}")
        verdict = "A higher" if lo > 0 else "A lower" if hi < 0 else "not told apart"
        rows.append([ctx, a, b, f"{len(ga[0])} tracks" if pr == "large" else "10 scenarios",
                     f"{len(ga)} / {len(gb)}", fmt(xa), fmt(xb),
                     f"{fmt(xa - xb)} [{fmt(lo)}, {fmt(hi)}]", verdict])  # fmt: skip
    if not rows:
        return None
    return {"header": ["campaign: context", "A", "B", "test set", "seeds A / B", "mean A",
                       "mean B", "A - B [95 % CI]", "verdict"], "rows": rows}  # fmt: skip


def verdicts(head: str, rows: list[list[str]], describe, tie: str = "not told apart") -> str:
    """'<head>: k of n differences have a 95 % interval that excludes zero: <each such row>',
    for a comparison table whose last column is the verdict (``tie`` where the CI holds 0);
    ``describe`` None gives the count alone."""
    sure = [r for r in rows if r[-1] != tie]
    txt = f"{head}: {len(sure)} of {len(rows)} differences have a 95 % interval that excludes zero"
    if describe is None:
        return txt
    return txt + (": " + "; ".join(esc(describe(r)) for r in sure) if sure else "")


def campaign_table(cells: dict[str, list[Run]]) -> dict | None:
    """The campaign cells (method x control x training colours): finished seeds, the mean and
    the IQM (Agarwal et al. 2021) of the larger test set's returns with two-level bootstrap
    95 % CIs (seeds, then tracks), and the brief's 10 scenarios beside them."""
    order = list(METHOD_NAMES)
    rows = []
    camp = sorted(((m[0].campaign, control_of(m[0]), colours_of(m[0]), order.index(m[0].method)), c)
                  for c, m in cells.items() if m[0].campaign and not is_study(m[0]))  # fmt: skip
    for (name, control, colours, _), c in camp:
        m = cells[c]
        large, brief = eval_groups(m, "large", "best"), eval_groups(m, "brief", "best")
        if not (large or brief):
            continue
        flat = [x for g in large for x in g]
        el = estimate(large)  # the mean's CI as in @tab:eval
        ilo, ihi = bootstrap_ci(large, stat=iqm) if large else (math.nan, math.nan)
        eb = estimate(brief)
        done = sum(r.completed for r in m)
        rows.append([name, METHOD_NAMES[m[0].method], control, colours,
                     f"{done} of {rn_planned(m)}",
                     ci_txt(el) if large else "–",
                     ci_txt((iqm(flat), ilo, ihi)) if large else "–",
                     ci_txt(eb) if brief else "–"])  # fmt: skip
    if not rows:
        return None
    return {"header": ["campaign", "method", "control", "training colours", "seeds finished",
                       "larger test set: mean [95 % CI]", "IQM [95 % CI]",
                       "10 scenarios: mean [95 % CI]"], "rows": rows}  # fmt: skip


def method_sentences(cells: dict[str, list[Run]]) -> list[str]:
    """What the method table holds, in words: how many differences exclude zero, and which."""
    table = method_table(cells)
    if table is None:
        methods = sorted({METHOD_NAMES[m[0].method] for m in cells.values()})
        return [
            "Only "
            + ", ".join(methods)
            + " has committed runs, so no two methods can be compared on equal terms yet "
            "(the four-method × two-mode campaign will add them under "
            + code("results/carracing/<campaign>/")
            + "; this section then fills itself)."
        ]
    rows = table["rows"]
    txt = verdicts(
        "@tab:methods compares the cells of one campaign pairwise (same recipe and budget)",
        rows,
        lambda r: (
            f"{r[1]} {'above' if r[-1] == 'A higher' else 'below'} {r[2]} "
            f"({r[0].split(': ', 1)[-1]})"
        ),
    )
    seeds = max(max(map(int, r[4].split(" / "))) for r in rows)
    if seeds < 3:
        txt += f" (at most {seeds} seed(s) per cell so far: the intervals cover tracks, not seeds)"
    return [txt + "."]


def validation_rows(run: Run) -> list[dict]:
    path = run.path / "validation.csv"
    if not path.is_file():
        return []
    from dqnlib.runs import read_episodes as _read

    try:
        return _read(path)
    except (ValueError, KeyError):
        return []


def q_gaps(cells: dict[str, list[Run]], last: int = 3) -> dict[str, list[list[float]]]:
    """Per cell and seed: the online net's max_a Q(s0, a) at validation-episode starts minus the
    discounted return then obtained, over the seed's last ``last`` validations."""
    gaps: dict[str, list[list[float]]] = {}
    for cell, members in cells.items():
        g = []
        for r in members:
            rows = [x for x in validation_rows(r) if "q_start" in x and "g_start" in x]
            if rows:
                g.append([x["q_start"] - x["g_start"] for x in rows[-last:]])
        if g:
            gaps[cell] = g
    return gaps


PLURAL = {"overestimates": "overestimate", "underestimates": "underestimate"}


def q_gap_table(cells: dict[str, list[Run]], last: int = 3) -> dict | None:
    """One row per cell that logs Q estimates: the bias with its 95 % CI and its sign."""
    rows = []
    for cell, g in q_gaps(cells, last).items():
        e = estimate(g)
        sign = "over" if e[1] > 0 else ("under" if e[2] < 0 else None)
        rows.append([cell_label(cell, cells[cell]), str(len(g)), ci_txt(e, 1),
                     f"{sign}estimates" if sign else "not resolved (CI includes 0)"])  # fmt: skip
    if not rows:
        return None
    return {"header": ["cell", "seeds", f"Q(s0) - discounted return, last {last} validations "
                       "[95 % CI]", "bias"], "rows": rows}  # fmt: skip


def q_gap_sentences(cells: dict[str, list[Run]], last: int = 3) -> list[str]:
    """The Q-estimate bias in words: where the table's rows sit, and which of the equal-terms
    pairs of method_pairs differ in it (95 % bootstrap CI of the difference)."""
    gaps = q_gaps(cells, last)
    if not gaps:
        return [
            "No run logs Q estimates yet (the campaign's runs write them to "
            + code("validation.csv")
            + "), so whether DQN overestimates and Double DQN corrects it is not measured here."
        ]
    rows = q_gap_table(cells, last)["rows"]
    signs: dict[str, int] = {}
    for r in rows:
        signs[r[-1]] = signs.get(r[-1], 0) + 1
    txt = "@tab:qgap: at the end of training, " + "; ".join(
        f"{n} of {len(rows)} cells {PLURAL.get(k, 'have no resolved bias')}"
        for k, n in signs.items()
    )
    cell_of_runs = {id(m): c for c, m in cells.items()}
    pairs = [(ctx, cell_of_runs[id(ma)], cell_of_runs[id(mb)], a, b)
             for ctx, a, b, ma, mb in method_pairs(cells)]  # fmt: skip
    # on equal terms: the runs that used their whole budget (a stopped run's last validations
    # are from earlier in training)
    done = q_gaps({c: [r for r in m if r.completed] for c, m in cells.items()}, last)
    pairs = [p for p in pairs if p[1] in done and p[2] in done]
    sure = []
    for ctx, ca, cb, a, b in pairs:
        _, _, lo, hi = difference(ca, done[ca], cb, done[cb], "in Q-estimate bias")
        if lo > 0 or hi < 0:
            where = ctx.split(": ", 1)[-1]
            sure.append(esc(f"{a} {'above' if lo > 0 else 'below'} {b} ({where})"))
    if pairs:
        txt += (f". Of the {len(pairs)} equal-terms pairs of @tab:methods (their runs that "
                f"finished their budget), {len(sure)} differ in this bias (95 % CI of the "
                "difference excludes 0)")  # fmt: skip
        txt += (": " + "; ".join(sure)) if sure else ""
    return [txt + "."]


def validated_campaign_root(runs: list[Run]) -> Path | None:
    """The first campaign directory (by name: part1) whose runs log validation."""
    roots = sorted({r.path.parent for r in runs if r.campaign and validation_rows(r)})
    return roots[0] if roots else None


def fig_q_estimates(runs: list[Run]) -> str | None:
    """dqnlib.analysis.plot_q_estimates for the first campaign whose runs log validation."""
    from dqnlib.analysis import plot_q_estimates

    root = validated_campaign_root(runs)
    if root is None:
        return None
    names = [r.path.name for r in runs if r.path.parent == root]  # --committed: only those
    fig = plot_q_estimates(root, completed_only=True, names=names)  # none still training
    return savefig(fig, "report_carracing_q_estimates.png")


def fig_campaign_curves(runs: list[Run]) -> str | None:
    """dqnlib.analysis.plot_campaign_curves (training and validation return, mean over seeds
    with a min-max band, per mode and method) for the method x mode campaign: the first
    campaign whose runs log validation, its standard-colour runs, completed ones only."""
    from dqnlib.analysis import plot_campaign_curves

    root = validated_campaign_root(runs)
    if root is None:
        return None
    fig = plot_campaign_curves(root, completed_only=True)
    fig.set_size_inches(12, 3.0)
    return savefig(fig, "report_carracing_campaign_curves.png")


def kernels_text(runs: list[Run]) -> str:
    """Which runs trained on dqnlib.kernels' faster CPU kernels (config.json 'runtime'; runs
    from before that file field used torch's stock kernels)."""
    fast = [r for r in runs if (r.meta.get("runtime") or {}).get("fast_kernels")]
    if not fast:
        return ""
    flushed = [r for r in fast if r.meta["runtime"].get("flush_denormal")]
    bench = ROOT / "bench" / "results" / "denormal_update.json"
    ratio = (
        f" ({json.loads(bench.read_text())['summary']['update_ratio_off_over_on']:.2f}x "
        "faster on a trained state, `bench/results/denormal_update.json`)"
        if bench.exists()
        else ""
    )
    flush = (
        f" {len(flushed)} of them (at least from their last restart) also flushed denormal "
        f"floats to zero{ratio}, which leaves the weights bit for bit the same."
        if flushed
        else ""
    )
    kept = [r for r in fast if r.meta["runtime"].get("keep_freed_memory")]
    mallopt = ROOT / "bench" / "results" / "recipe_mallopt.json"
    speed = ""
    if mallopt.exists():
        fps = json.loads(mallopt.read_text())[-1]["frames_per_s"]
        speed = (f" ({fmt(fps['small_inproc'])} env frames/s end to end against "
                 f"{fmt(fps['small_inproc_nokeep'])} without it, "
                 "`bench/results/recipe_mallopt.json`)")  # fmt: skip
    if kept:
        flush += (
            f" {len(kept)} (from their last restart) also kept freed heap memory, so the "
            f"update's temporaries stop faulting fresh pages in{speed}."
        )
    return (
        f"{len(fast)} of the {len(runs)} runs trained with `dqnlib.kernels` (the first conv "
        "layer's weight gradient computed as a dilated convolution, and fused Adam: the same "
        "maths in less time per update (bench/README.md), results that differ from torch's stock "
        "kernels by rounding as they do between CPU models); the others with torch's stock "
        "kernels (each run's `config.json`, `runtime`)." + flush
    )


def train_vs_eval(runs: list[Run]) -> list[str]:
    """Where each run's best rolling training mean falls against its 10-scenario test interval,
    counted (the per-run numbers are in the README table and @tab:eval)."""
    above = inside = below = 0
    for r in runs:
        ev = carracing_evals(r).get(("brief", "best"))
        if not ev or not math.isfinite(r.best20()):
            continue
        e = estimate([ev["static"]["returns"] + ev["randomized"]["returns"]])
        b = r.best20()
        above, inside, below = above + (b > e[2]), inside + (e[1] <= b <= e[2]), below + (b < e[1])
    n = above + inside + below
    if not n:
        return []
    return [
        f"The best {WINDOW}-episode training mean is not a test score: it lies above the run's "
        f"10-scenario interval for {above} of {n} runs, inside it for {inside} and below it for "
        f"{below}. (The campaign's runs choose their reported policy on validation tracks; the "
        "older single runs chose it by this training mean.)"
    ]


def randomized_pairs(cells: dict[str, list[Run]]) -> list[tuple[str, str, list[str]]]:
    """Each random-colour training cell with its standard-colour twin (same method and
    control; the same campaign where there is one) and why they are not on equal terms
    (budgets, runs stopped early), if they are not."""
    pairs = []
    for c, m in cells.items():
        if not m[0].env.get("randomize"):
            continue
        twins = [c2 for c2, m2 in cells.items() if not m2[0].env.get("randomize")
                 and m2[0].method == m[0].method and control_of(m2[0]) == control_of(m[0])]  # fmt: skip
        twins.sort(key=lambda c2: cells[c2][0].campaign != m[0].campaign)
        if not twins:
            continue
        ra, rb = m, cells[twins[0]]
        budgets = sorted({r.budget for r in ra}), sorted({r.budget for r in rb})
        stopped = [r.name for r in ra + rb if not r.completed]
        why = []
        if budgets[0] != budgets[1]:
            why.append(f"budgets {'/'.join(f'{b:,}' for b in budgets[0])} vs "
                       f"{'/'.join(f'{b:,}' for b in budgets[1])} agent steps")  # fmt: skip
        if stopped:
            why.append("stopped before the budget: " + ", ".join(code(n) for n in stopped))
        pairs.append((c, twins[0], why))
    return pairs


RANDOM_KINDS = (("randomized", "random"), ("static", "standard"))


def randomized_data(cells: dict[str, list[Run]]) -> dict:
    """Random-colour training against its standard-colour twin: one table row per pair, test
    set and test colours (the 10 scenarios only for a pair without a larger test set; means,
    the difference with its 95 % bootstrap CI, the verdict); one sentence per pair for the body
    (on equal terms or why not) and one sentence for the conclusion: the verdicts on the larger
    test set of the pairs on equal terms, counted per test colour, and the pair with the largest
    difference on random-colour tracks with its numbers (the table has every pair)."""
    pairs = randomized_pairs(cells)
    if not pairs:
        return {"text": ["No run trained with random colours is committed yet."],
                "table": None, "summary": []}  # fmt: skip
    rows, text = [], []
    equal: dict[str, list[tuple[float, str, str]]] = {}  # kind -> (difference, verdict, numbers)
    for rnd, std, why in pairs:
        ra, rb = cells[rnd], cells[std]
        what = f"{METHOD_NAMES[ra[0].method]}, {control_of(ra[0])}"
        camps = f"{ra[0].campaign or '–'} / {rb[0].campaign or '–'}"
        if why:  # the pairs themselves are the table's rows
            text.append(f"{esc(what)} [{esc(camps)}] (" + "; ".join(why) + ")")
        large = False
        for proto, proto_txt in (("large", "larger test set"), ("brief", "10 scenarios")):
            if proto == "brief" and large:  # its 10 scenarios are in the evaluation table
                continue
            for kind, kind_txt in RANDOM_KINDS:
                ga, gb = eval_groups(ra, proto, "best", kind), eval_groups(rb, proto, "best", kind)
                if not (ga and gb):
                    continue
                xa, xb, lo, hi = difference(rnd, ga, std, gb, f"{kind} tracks of the {proto_txt}")
                verdict = (
                    "random higher" if lo > 0 else "random lower" if hi < 0 else "not told apart"
                )
                rows.append([f"{what} [{camps}]", proto_txt, kind_txt, f"{len(ga)} / {len(gb)}",
                             fmt(xa), fmt(xb), f"{fmt(xa - xb)} [{fmt(lo)}, {fmt(hi)}]",
                             verdict])  # fmt: skip
                if proto == "large":
                    large = True
                    if not why:
                        equal.setdefault(kind_txt, []).append((
                            xa - xb, verdict.removeprefix("random "),
                            f"{esc(what)}, {esc(camps)}: {fmt(xa)} vs {fmt(xb)}, "
                            f"{fmt(xa - xb)} [{fmt(lo)}, {fmt(hi)}]"))  # fmt: skip
    summary = []
    if equal:
        n = max(len(v) for v in equal.values())
        parts = []
        for kind_txt in ("random", "standard"):
            got = equal.get(kind_txt)
            if not got:
                continue
            if len(got) == 1:  # one pair: its verdict and numbers
                parts.append(f"on {kind_txt}-colour tracks {got[0][1]} ({got[0][2]})")
                continue
            counts = Counter(g[1] for g in got)  # in first-seen order
            part = f"on {kind_txt}-colour tracks " + ", ".join(
                f"{v} in {c} of {len(got)}" for v, c in counts.items()
            )
            if kind_txt == "random":
                part += f" (largest difference: {max(got)[2]})"
            parts.append(part)
        summary.append(f"Training with random colours against the same recipe on standard "
                       f"colours ({n} pair{'s' if n > 1 else ''} on equal terms, larger test "
                       f"set, @tab:random): " + "; ".join(parts) + ".")  # fmt: skip
    table = {"header": ["method, control [campaigns: random / standard]", "test set",
                        "test colours", "seeds", "random-colour training",
                        "standard-colour training", "difference [95 % CI]", "verdict"],
             "rows": rows} if rows else None  # fmt: skip
    # one paragraph: each random-colour cell and its standard-colour twin
    cells_txt = (f"each of the {len(pairs)} random-colour training cells with its"
                 if len(pairs) > 1 else "the random-colour training cell with its")  # fmt: skip
    head = (
        f"@tab:random compares {cells_txt} standard-colour twin"
        if table is not None  # else no pair has evaluations on both sides
        else f"No test evaluation yet to compare {cells_txt} standard-colour twin"
    )
    tail = "; not on equal terms: " + "; ".join(text) if text else ", all on equal terms"
    return {"text": [head + tail + "."], "table": table, "summary": summary}


# ----------------------------------------------------------------------------- hyperparameters
def field_docs() -> dict[str, str]:
    """The docstring under each DQNConfig field (config.py), first sentence."""
    src = (ROOT / "dqnlib" / "config.py").read_text()
    tree = ast.parse(src)
    docs: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ClassDef) and node.name == "DQNConfig":
            body = node.body
            for a, b in zip(body, body[1:], strict=False):
                if isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name):
                    if (
                        isinstance(b, ast.Expr)
                        and isinstance(b.value, ast.Constant)
                        and isinstance(b.value.value, str)
                    ):
                        # reST literals (``x``) read as plain words in the table
                        text = " ".join(b.value.value.replace("``", "").split())
                        first = re.split(r"\.\s+(?=[A-Z])", text)[0]
                        docs[a.target.id] = first.rstrip(".") + "."
    return docs


def show(v) -> str:
    if v is None:
        return "none"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, int):
        return f"{v:,}"
    if isinstance(v, list | tuple):
        if v and all(isinstance(x, list | tuple) for x in v):
            return ", ".join("(" + ",".join(map(str, x)) + ")" for x in v)
        return "(" + ", ".join(map(str, v)) + ")"
    return str(v)


def values_txt(values: list[tuple[str, object]]) -> str:
    """'v' if all runs share it, else 'v1 (run a, run b); v2 (run c)'."""
    by: dict[str, list[str]] = {}
    for name, v in values:
        by.setdefault(show(v), []).append(name)
    if len(by) == 1:
        return next(iter(by))

    def who(ns: list[str]) -> str:
        return ", ".join(ns) if len(ns) <= 3 else f"{len(ns)} runs"

    return "; ".join(f"{v} ({who(ns)})" for v, ns in by.items())


SKIP_DQN = {"extra", "double", "dueling", "seed"}


def hp_table(runs: list[Run], image: bool, label=None, budgets: bool = True) -> dict:
    """Agent settings, one value per setting or the runs (``label(run)``) where they differ;
    ``budgets``: also the step budget and the steps run."""
    if not runs:
        return {"header": [], "rows": []}
    if label is not None:
        runs = [RunLabel(r, label(r)) for r in runs]
    docs = field_docs()
    keys = [k for k in dict.fromkeys(k for r in runs for k in r.dqn) if k not in SKIP_DQN]
    rows = []
    vector = [r for r in runs if len(r.meta.get("obs_shape", [0, 0])) == 1]
    from dqnlib.config import DQNConfig

    # a field added after a run was saved: that run used its default
    defaults = json.loads(json.dumps(DQNConfig().to_dict()))
    for k in keys:
        vals = [(r.name, r.dqn.get(k, defaults.get(k))) for r in runs]
        if k == "conv" and not image:
            continue  # MLP runs have no conv trunk
        if k == "map_conv" and image:
            continue  # the robot's pose + map nets only
        rows.append([k, values_txt(vals), docs.get(k, "")])
    rows.append(["optimizer", "Adam (torch.optim.Adam)", "updates the online net; lr above"])
    rows.append(
        [
            "method flags",
            values_txt([(r.name, METHOD_NAMES[r.method]) for r in runs]),
            "double: eq. 5 target; dueling: eq. 7 head",
        ]
    )
    rows.append(["seed", values_txt([(r.name, r.seed) for r in runs]), "one training run per seed"])
    if budgets:
        rows.append(
            [
                "step budget",
                values_txt([(r.name, r.budget) for r in runs]),
                "agent steps (decisions) per run",
            ]
        )
        # the steps each run got are in the runs tables (one value per run: too long here)
    if vector and not image:
        rows.append(
            [
                "input",
                values_txt([(r.name, r.meta.get("obs_shape")) for r in runs]),
                "observation vector length",
            ]
        )
    return {"header": ["setting", "value (runs where they differ)", "meaning"], "rows": rows}


ENV_DOCS = {
    "continuous": "UseContinuousControl: the Box action env driven through an action set",
    "action_set": "discrete set of [steer, gas, brake] vectors (continuous mode)",
    "randomize": "UseRandomize: random colours every episode (domain_randomize)",
    "same_track": "fixed track seed; none = a new random track every episode",
    "frame_stack": "consecutive decisions' frames stacked as the state",
    "action_repeat": "env frames each decision is held (rewards summed)",
    "grayscale": "frames converted to one grey channel",
    "resize": "frames resized to this square size (pixels)",
    "crop_bar": "indicator bar cropped away",
    "early_stop_patience": "training only: episode cut after this many negative-reward decisions in a row; none = off",
    "early_stop_grace": "decisions at an episode's start never cut (the zoom-in)",
    "tile_skip_stop": "training only: episode ended (terminal) when the car leaves a tile behind",
    "fast": "byte-identical faster renderer (FastCarRacing)",
    "max_episode_steps": "frames per episode (the env's 1000)",
}


def env_table(runs: list[Run], defaults: dict) -> dict:
    keys = list(dict.fromkeys([*defaults, *(k for r in runs for k in r.env if k != "name")]))
    rows = []
    for k in keys:
        vals = [(r.name, r.env.get(k, defaults.get(k))) for r in runs]
        if k == "max_episode_steps":
            vals = [(n, v or 1000) for n, v in vals]
        rows.append([k, values_txt(vals), ENV_DOCS.get(k, "")])
    return {"header": ["env setting", "value (runs where they differ)", "meaning"], "rows": rows}


def flat_config(r: Run) -> dict[str, str]:
    f = {f"dqn.{k}": show(v) for k, v in r.dqn.items() if k not in ("seed", "extra")}
    f.update({f"env.{k}": show(v) for k, v in r.env.items()})
    f["total_steps"] = show(r.budget)
    return f


STUDY_SPEC = ROOT / "experiments" / "part1_study.toml"
"""Issue 14's one-factor-at-a-time study (a campaign with [[vary]] factors)."""


def study_spec_data() -> dict:
    """The study as its spec defines it: per factor value the seeds done, the test mean with
    its two-level bootstrap CI and the area under the validation curve; one sentence per value
    whose difference from the baseline's runs has a CI that excludes 0, one for the rest, and
    one figure (a panel per factor). Baseline runs are the spec's main runs (another
    campaign's, reused)."""
    from dqnlib.analysis import study_runs
    from dqnlib.campaign import parse_spec

    empty = {"table": None, "figure": None}
    try:
        campaign = parse_spec(STUDY_SPEC, results=RESULTS)
    except (OSError, ValueError) as e:
        return {"text": [esc(f"{STUDY_SPEC.name} could not be read: {e}")], **empty}
    runs = study_runs(campaign)
    if COMMITTED_ONLY:
        keep = tracked([r["dir"] / "config.json" for r in runs])
        for r in runs:
            if (r["dir"] / "config.json").resolve() not in keep:
                r["completed"], r["returns"] = False, []
    main = next(r for r in campaign.runs if r.group == "main")
    recipe = f"{METHOD_NAMES[main.method]}, {main.mode} mode"
    planned = [r for r in runs if r["factor"] != "baseline"]
    done = [r for r in planned if r["completed"]]
    counts: dict[str, list[int]] = {}  # factor -> [runs planned, runs done], for @tab:levers
    for r in planned:
        c = counts.setdefault(r["factor"], [0, 0])
        c[0], c[1] = c[0] + 1, c[1] + bool(r["completed"])
    empty["counts"] = counts
    base = [r["returns"] for r in runs if r["factor"] == "baseline" and r["completed"]]
    n_values = sum(len(f.labels) for f in campaign.factors)
    extra = sorted(r["seed"] for r in runs if r.get("extra_seed") and r["completed"])
    extra_txt = (
        f" (seed{'s' if len(extra) > 1 else ''} {', '.join(map(str, extra))} beyond the "
        f"study's own: the campaign trained {'them' if len(extra) > 1 else 'it'} with the same "
        "settings)"
        if extra
        else ""
    )
    intro = (
        f"The study ({code('experiments/part1_study.toml')}) varies one factor at a time around "
        f"the campaign's {recipe} ({len(campaign.factors)} factors, {n_values} values besides "
        f"the baseline's, seeds {', '.join(map(str, sorted({r['seed'] for r in planned})))}, "
        f"each run with the campaign's budget, validation and test; the baseline's runs are the "
        f"campaign's own). {len(done)} of its {len(planned)} runs are done; the baseline has "
        f"{len(base)} finished seed{'s' if len(base) != 1 else ''}{extra_txt}."
    )
    removed = [r for r in done if (r["dir"] / "model_removed.json").exists()]
    if removed:  # scripts/commit_finished.py --drop-weights
        seeds = sorted({r["seed"] for r in removed})
        intro += (
            f" To keep {code('results/')} small, {len(removed)} of the done runs (seed"
            f"{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}) are committed "
            f"without their weights: each run's {code('model_removed.json')} holds the sha256 of "
            "the weights its evaluation files were measured on."
        )
    v = campaign.validation or {}
    length = training_length_text(
        [r["dir"] for r in runs if r["factor"] == "baseline" and r["completed"]],
        main.steps, v.get("every", 10_000), v.get("tracks", 5),
    )  # fmt: skip
    if not done:
        return {"text": [intro + " The table, the figure and the effect of each factor appear "
                         "here when its runs are committed.", *([length] if length else [])],
                **empty}  # fmt: skip
    rows = [["(baseline)", "all at the baseline's value", str(len(base)),
             ci_txt(estimate(base)) if base else "–",
             fmt(float(np.nanmean([r["val_auc"] for r in runs
                                   if r["factor"] == "baseline" and r["completed"]])))
             if base else "–"]]  # fmt: skip
    effects, flat, single, panels = [], [], [], []
    for f in campaign.factors:
        panel = []
        for label in f.labels:
            mine = [r for r in planned if r["factor"] == f.name and r["label"] == label]
            g = [r["returns"] for r in mine if r["completed"]]
            aucs = [r["val_auc"] for r in mine if r["completed"]]
            rows.append([f.name, label, f"{len(g)} of {len(mine)}",
                         ci_txt(estimate(g)) if g else "–",
                         fmt(float(np.nanmean(aucs))) if aucs else "–"])  # fmt: skip
            value = next(iter(f.settings[f.labels.index(label)].values()), None)
            panel.append((label, [float(np.mean(x)) for x in g], value))
            if g and base:
                ma, mb, lo, hi = difference(f"{f.name}={label}", g, "baseline", base, "study")
                what = f"{f.name} = {label}"
                if len(g) < 2:  # no seed-to-seed spread in its interval: no verdict yet
                    single.append(f"{what} ({signed(ma - mb)})")
                elif lo > 0 or hi < 0:
                    effects.append(
                        esc(compare(what, g, "the baseline", base, "on the test tracks"))
                    )
                else:
                    flat.append(f"{what} ({signed(ma - mb)} [{signed(lo)}, {signed(hi)}])")
        base_value = next(iter(f.baseline_setting.values()), None)
        panels.append((f.name, f.baseline_label, panel, base_value if f.numeric() else None))
    text = [intro, *effects]
    compared = len(effects) + len(flat)
    if effects and compared > 1:  # many intervals at 95 % each: some exclude 0 by chance
        text.append(esc(
            f"These are {compared} comparisons with the baseline, each at 95 %: about "
            f"{compared / 20:.2g} of them would exclude 0 by chance alone, so "
            + (f"each of the {len(effects)} above is a lead" if len(effects) > 1
               else "the one above is a lead")
            + " for more seeds, not a finding."
        ))  # fmt: skip
    if flat:
        text.append(esc(
            "No measurable difference from the baseline (the difference's 95 % CI includes 0): "
            + "; ".join(flat) + "."
        ))  # fmt: skip
    if single:
        text.append(esc(
            "With one seed done, not compared yet (one seed's interval over its tracks holds "
            "none of the seed-to-seed spread), difference of the means from the baseline: "
            + "; ".join(single) + "."
        ))  # fmt: skip
    text += [length] if length else []
    base_means = [float(np.mean(x)) for x in base]
    return {
        "text": text,
        "counts": counts,
        "table": {
            "header": ["factor", "value", "seeds done", "test mean [95 % CI]", "validation AUC"],
            "rows": rows,
        },
        "figure": figure(study_figure(panels, base_means), "the study figure was not drawn"),
    }


def training_length_text(dirs: list[Path], steps: int, every: int, tracks: int) -> str:
    """Training length, read off the baseline's validation curves (the study gives it no runs
    of its own): the seeds' mean validation return at each fifth of the budget (the validation
    nearest to it, within half a validation interval), and what the last 40 % changed per seed.

    >>> training_length_text([], 100, 20, 5)
    ''
    """
    from dqnlib.runs import read_episodes

    marks = [round(steps * k / 5) for k in range(1, 6)]
    curves = []
    for d in dirs:
        try:
            rows = read_episodes(Path(d) / "validation.csv")
        except (OSError, ValueError, KeyError):
            continue
        at = []
        for m in marks:
            near = min(rows, key=lambda r: abs(r["steps"] - m), default=None)
            at.append(near["mean"] if near and abs(near["steps"] - m) <= every / 2 else None)
        if None not in at:
            curves.append(at)
    if not curves:
        return ""
    means = np.mean(curves, axis=0)
    pts = ", ".join(f"{fmt(float(v))} at {m:,}" for v, m in zip(means, marks, strict=True))
    gain = [c[-1] - c[2] for c in curves]
    n = len(curves)
    return (
        f"Training length has no runs of its own: it is read off the baseline's validation "
        f"curves ({n} seed{'s' if n != 1 else ''}, {tracks} validation tracks each time, "
        f"@fig:curves for the training returns). Their mean validation return is {pts} agent "
        f"steps; over the last 40 % of the budget ({marks[2]:,} to {marks[-1]:,} steps) it "
        f"changed by {', '.join(signed(g) for g in gain)} per seed (mean "
        f"{signed(float(np.mean(gain)))}), a reading on few seeds and tracks, not a test."
    )


def study_figure(panels, base_means: list[float]) -> str:
    """One small panel per factor: each seed's test mean per value, the baseline in black;
    a numeric factor's values in increasing order."""
    import matplotlib.pyplot as plt

    n = len(panels)
    cols = min(5, n)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(1.6 * cols + 0.4, 1.7 * rows + 0.3),
                             sharey=True, squeeze=False)  # fmt: skip
    for ax, (name, base_label, panel, base_value) in zip(axes.flat, panels, strict=False):
        entries = [(base_label, base_means, base_value, True)]
        entries += [(lab, pts, v, False) for lab, pts, v in panel]
        if base_value is not None:  # numeric: by value
            entries.sort(key=lambda e: e[2])
        labels = [e[0] for e in entries]
        for x, (_, pts, _, is_base) in enumerate(entries):
            color = "k" if is_base else "C0"
            ax.plot([x] * len(pts), pts, "o", ms=3, color=color, alpha=0.7)
            if pts:
                ax.plot([x - 0.25, x + 0.25], [np.mean(pts)] * 2, color=color, lw=1.5)
        ax.set_xticks(range(len(labels)), labels, fontsize=6, rotation=20)
        ax.set_title(name, fontsize=7)
        ax.tick_params(axis="y", labelsize=6)
        ax.grid(alpha=0.3, axis="y")
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    for ax in axes[:, 0]:
        ax.set_ylabel("test mean return", fontsize=6)
    fig.tight_layout()
    return savefig(fig, "report_study.png")


# ----------------------------------------------------------------------------- Part II
RN_GOALS = {("empty", "PoseOnly"): 0.99, ("obstacles", "PoseAndLocalMapInline"): 0.95}
"""Issue 15's success goals per (scenario, observation mode) on held-out pairs."""


class RunLabel:
    """A run seen under another name (its configuration) by the settings tables."""

    def __init__(self, run: Run, name: str):
        self._run, self.name = run, name

    def __getattr__(self, attr):
        return getattr(self._run, attr)


def rn_tests(ev: dict) -> dict[str, dict]:
    """policy -> test set name -> result dict (held_out, default, and any named test set)."""
    out = {}
    for pol in ("best", "final"):
        sets = ev.get(pol)
        if isinstance(sets, dict):
            out[pol] = {k: v for k, v in sets.items() if isinstance(v, dict) and "outcomes" in v}
    return out


def rn_config(run: Run) -> str:
    """A robot run's configuration: its name without the seed (seeds of one config pool)."""
    from dqnlib.robotnav_eval import config_name

    return config_name(run.name)


def rn_configs(runs: list[Run]) -> dict[str, list[Run]]:
    out: dict[str, list[Run]] = {}
    for r in runs:
        out.setdefault(rn_config(r), []).append(r)
    return out


def cell_prefix(run: Run) -> str:
    """A campaign run's name without its seed: ``dqn-discrete-s1`` -> ``dqn-discrete``."""
    head, sep, seed = run.path.name.rpartition("-s")
    return head if sep and seed.isdigit() else run.path.name


def frozen_campaign(run: Run):
    """The campaign of a run's dir from the frozen spec beside it, or None (none, unreadable)."""
    from dqnlib.campaign import parse_spec

    d = run.path.parent
    spec = next((p for p in (d / "spec.toml", d / "spec.json") if p.exists()), None)
    if spec is None:
        return None
    try:
        return parse_spec(spec, results=RESULTS)
    except (OSError, ValueError):
        return None


def car_planned(members: list[Run]) -> int:
    """How many seeds a Part I cell's campaign plans (its frozen spec beside the runs), or the
    runs on disk where there is no spec (a single run outside a campaign: 1)."""
    r = members[0]
    c = frozen_campaign(r) if r.campaign else None
    if c is None:
        return len(members)
    mine = cell_prefix(r)
    planned = sum(x.name.rpartition("-s")[0] == mine and c.trains(x) for x in c.runs)
    return max(len(members), planned)


def car_closed(members: list[Run]) -> list[int]:
    """The seeds among a Part I cell's runs that their campaign's frozen spec closes (``[closed]``:
    stopped for good before the budget, evaluated as they stopped)."""
    c = frozen_campaign(members[0]) if members[0].campaign else None
    return [] if c is None else sorted(m.seed for m in members if m.path.name in c.closed)


def rn_planned(members: list[Run]) -> int:
    """How many seeds the configuration's campaign plans (its frozen spec beside the runs),
    or the runs on disk where there is no spec."""
    from dqnlib.robotnav_eval import config_name

    c = frozen_campaign(members[0])
    if c is None:
        return len(members)
    mine = config_name(members[0].path.name)
    return max(len(members), sum(config_name(r.name) == mine and c.trains(r) for r in c.runs))


def rn_pooled(members: list[Run], pol: str = "best", part: str = "held_out") -> dict:
    """Outcomes of a configuration's evaluated runs, pooled; the others listed. A campaign's
    run (its dir has the frozen spec.toml beside it) counts only once it is complete, since it
    may still be training; an ablation run that stopped early counts and is marked
    (``stopped``: the runs that stopped before their budget)."""
    done, left, per_seed, oc = [], [], [], []
    for r in members:
        t = (rn_tests(r.evals.get("eval.json") or {}).get(pol) or {}).get(part)
        managed = (r.path.parent / "spec.toml").exists() or (r.path.parent / "spec.json").exists()
        if t and (r.completed or not managed):
            done.append(r)
            per_seed.append(t["outcomes"].count("success") / len(t["outcomes"]))
            oc += t["outcomes"]
        else:
            left.append(r)
    stopped = [r for r in done if not r.completed]
    return {"done": done, "left": left, "per_seed": per_seed, "outcomes": oc, "stopped": stopped}


def rn_rate_txt(oc: list[str]) -> str:
    s = wilson(oc.count("success"), len(oc))
    return f"{pct1(s[0])} [{pct1(s[1])}, {pct1(s[2])}]"


def rn_group(run: Run) -> str:
    groups = {"part2": "main", "part2_select": "main", "part2_long": "main",
              "part2_levers": "lever"}  # fmt: skip
    return groups.get(run.campaign, run.campaign or "other")


def part2_data() -> dict:
    runs = discover("robotnav")
    configs = rn_configs(runs)
    d: dict = {"n_runs": len(runs), "n_configs": len(configs)}
    rows = []
    for cfg, members in configs.items():
        r0 = members[0]
        rows.append(
            [
                cfg,
                str(r0.env.get("scenario")),
                str(r0.env.get("mode")),
                ", ".join(str(r.seed) for r in members),
                seeds_budget_txt(members),
                str(sum(len(r.episodes) for r in members)),
                f"{sum(r.wall_s() for r in members) / 60:.0f}",
                fmt(float(np.mean([r.best20() for r in members]))),
                fmt(float(np.mean([r.last20() for r in members]))),
            ]
        )
    d["runs"] = {
        "header": ["configuration", "scenario", "observation", "seeds", "agent steps of budget",
                   "episodes", "wall min (sum)", f"best {WINDOW}-ep", f"last {WINDOW}-ep"],
        "rows": rows,
    }  # fmt: skip
    rows = []
    for cfg, members in configs.items():
        pols = ("best", "final") if rn_group(members[0]) == "main" else ("best",)
        for pol in pols:
            p = rn_pooled(members, pol)
            oc = p["outcomes"]
            if not oc:
                continue
            dflt = [
                (rn_tests(r.evals["eval.json"]).get(pol) or {}).get("default") for r in p["done"]
            ]
            n = len(oc)
            rows.append(
                [
                    cfg,
                    pol,
                    f"{len(p['done'])} of {rn_planned(members)}"
                    + (f" ({len(p['stopped'])} stopped early)" if p["stopped"] else ""),
                    ", ".join(pct1(x) for x in p["per_seed"]),
                    str(n),
                    rn_rate_txt(oc),
                    pct1(oc.count("collision") / n),
                    pct1(oc.count("timeout") / n),
                    " ".join(t["outcomes"][0][0].upper() for t in dflt if t) or "–",
                ]
            )
    d["tests"] = {
        "header": ["configuration", "policy", "seeds done", "success per seed", "n pairs",
                   "success pooled [Wilson 95 %]", "collision", "timeout", "default pair"],
        "rows": rows,
    }  # fmt: skip
    rows = []
    for cfg, members in configs.items():
        if rn_group(members[0]) != "main":
            continue
        p = rn_pooled(members, "best")
        cases: dict[str, list[str]] = {}
        for r in p["done"]:
            hc = (r.evals["eval.json"].get("best") or {}).get("hard_cases")
            for name, out in zip(hc["names"], hc["outcomes"], strict=True) if hc else ():
                cases.setdefault(name, []).append(out[0].upper())
        if cases:
            rows.append([cfg, "; ".join(f"{n.replace('_', ' ')}: {''.join(o)}"
                                        for n, o in cases.items())])  # fmt: skip
    d["hard"] = {"header": ["configuration", "named case: outcome per seed (best policy)"],
                 "rows": rows}  # fmt: skip
    d["text"] = part2_sentences(configs)
    d["compare"] = part2_compare_table(configs)
    d["summary"] = part2_summary(configs) or d["text"][:1]  # the conclusion's (page limit)
    firsts = [m[0] for m in configs.values()]
    d["hp"] = hp_table(firsts, image=False, label=rn_config, budgets=False)
    env_rows = []
    extras = [
        {k: v for k, v in m[0].env.items() if k not in ("name", "scenario", "mode")}
        for m in configs.values()
    ]
    common = {k: v for k, v in (extras[0] if extras else {}).items()
              if all(e.get(k, object()) == v for e in extras)}  # fmt: skip
    for (cfg, members), extra in zip(configs.items(), extras, strict=True):
        r = members[0]
        own = {k: v for k, v in extra.items() if k not in common}
        env_rows.append(
            [
                cfg,
                str(r.env.get("scenario")),
                str(r.env.get("mode")),
                ", ".join(f"{k}={show(v)}" for k, v in own.items()) or "–",
            ]
        )
    d["env_settings"] = {
        "header": ["configuration", "scenario", "observation", "its own env settings"],
        "rows": env_rows,
    }
    d["env_common"] = ", ".join(f"{k}={show(v)}" for k, v in common.items()) or "none"
    changes = load(RESULTS / "robotnav" / "env_changes.json")
    if isinstance(changes, list) and changes:
        d["changes"] = {
            "header": ["change", "why", "before", "after"],
            "rows": [
                [str(c.get(k, "")) for k in ("change", "why", "before", "after")]
                for c in changes
                if isinstance(c, dict)
            ],
        }
    else:
        d["changes"] = None
    d["env"] = robotnav_env_facts()
    return d


def rn_goal_sentence(cfg: str, members: list[Run], p: dict, brief: bool = False) -> str:
    """One configuration's pooled held-out success with its interval, checked against its goal;
    ``brief`` (the conclusion): without the per-seed rates and the collision rate, which the
    body's tables give."""
    r0 = members[0]
    key = (str(r0.env.get("scenario")), str(r0.env.get("mode")))
    n_all, n_done = rn_planned(members), len(p["done"])
    if not p["outcomes"]:
        return esc(f"{cfg}: no finished, evaluated run yet ({n_all} planned).")
    oc = p["outcomes"]
    rate, (lo, hi) = oc.count("success") / len(oc), wilson(oc.count("success"), len(oc))[1:]
    if brief:
        txt = (f"{cfg} ({key[0]}, {key[1]}; {n_done} of {n_all} seeds): {pct1(rate)} of "
               f"{len(oc)} held-out pairs (Wilson 95 % {pct1(lo)} to {pct1(hi)})")  # fmt: skip
    else:
        txt = (
            f"{cfg} ({key[0]}, {key[1]}; {n_done} of {n_all} seeds finished): best policies "
            f"reach the goal on {pct1(rate)} of {len(oc)} held-out pairs pooled (Wilson 95 % "
            f"{pct1(lo)} to {pct1(hi)}; per seed {', '.join(pct1(x) for x in p['per_seed'])}), "
            f"{pct1(oc.count('collision') / len(oc))} collisions"
        )
    goal = RN_GOALS.get(key)
    if goal is not None:
        if lo >= goal:
            verdict = f"the goal of {pct(goal)} is met" + ("" if brief else ", with the whole "
                                                            "interval above it")  # fmt: skip
        elif rate >= goal:
            verdict = f"the goal of {pct(goal)} is met by the point estimate, not by the interval"
        else:
            verdict = f"the goal of {pct(goal)} is not met"
        if n_done < 3:
            verdict += f" (only {n_done} seed(s); the goal asks for 3)"
        txt += f"; {verdict}"
    return esc(txt + ".")


def part2_pairs(configs: dict[str, list[Run]]) -> list[tuple[str, list, str, list, str]]:
    """The comparisons of Part II: the local map against PoseOnly among obstacles (seeds
    pooled); every other main configuration and every lever against part2's runs of the same
    seeds. (a, a's outcomes, b, b's outcomes, on what)."""
    main = {c: m for c, m in configs.items() if rn_group(m[0]) == "main"}
    pooled = {c: rn_pooled(m) for c, m in main.items()}
    out = []
    by_key: dict = {}
    for cfg, m in main.items():
        by_key.setdefault((str(m[0].env.get("scenario")), str(m[0].env.get("mode"))), cfg)
    a, b = by_key.get(("obstacles", "PoseAndLocalMapInline")), by_key.get(("obstacles", "PoseOnly"))
    if a and b and pooled[a]["outcomes"] and pooled[b]["outcomes"]:
        out.append((a, pooled[a]["outcomes"], b, pooled[b]["outcomes"], "seeds pooled"))
    others = [c for c, m in main.items() if m[0].campaign != "part2"]
    others += [c for c, m in configs.items() if rn_group(m[0]) == "lever"]
    for cfg in others:
        m = configs[cfg]
        tail = cfg.split("/", 1)[-1]
        if rn_group(m[0]) == "lever":  # <factor>=<value>-<the run it varies>
            head, sep, rest = tail.partition("-")
            tail = rest if sep and "=" in head else ""
        else:  # another campaign's configuration: part2's of the same scenario and observation
            key = (m[0].env.get("scenario"), m[0].env.get("mode"))
            twin = next((c for c, m2 in main.items() if m2[0].campaign == "part2"
                         and (m2[0].env.get("scenario"), m2[0].env.get("mode")) == key), None)  # fmt: skip
            tail = twin.split("/", 1)[-1] if twin else ""
        base_cfg = f"part2/{tail}"
        p = rn_pooled(m)
        if not tail or base_cfg not in configs or not p["outcomes"]:
            continue
        seeds = {r.seed for r in p["done"]}
        base = rn_pooled([r for r in configs[base_cfg] if r.seed in seeds])
        if len(base["done"]) == len(seeds):
            out.append((cfg, p["outcomes"], base_cfg, base["outcomes"],
                        f"same seeds ({len(seeds)})"))  # fmt: skip
    return out


def part2_compare_table(configs: dict[str, list[Run]]) -> dict | None:
    """part2_pairs as rows: both success rates, the difference with its bootstrap 95 % CI
    over start/goal pairs, and the verdict that CI allows."""
    rows = []
    for a, oa, b, ob, what in part2_pairs(configs):
        ra, rb, lo, hi = rate_difference(a, oa, b, ob, what)
        verdict = "A more goals" if lo > 0 else "A fewer goals" if hi < 0 else "not told apart"
        rows.append([a, b, what, f"{len(oa)} / {len(ob)}", pct1(ra), pct1(rb),
                     f"{signed(100 * (ra - rb), 1)} [{signed(100 * lo, 1)}, "
                     f"{signed(100 * hi, 1)}]",
                     verdict])  # fmt: skip
    if not rows:
        return None
    return {"header": ["A", "B", "on", "pairs A / B", "success A", "success B",
                       "A - B, points [95 % CI]", "verdict"], "rows": rows}  # fmt: skip


def part2_sentences(configs: dict[str, list[Run]]) -> list[str]:
    """The main configurations against their goals (pooled over seeds with Wilson intervals,
    finished runs only), then what the comparison table shows."""
    main = {c: m for c, m in configs.items() if rn_group(m[0]) == "main"}
    if not main:
        return ["No Part II campaign run (experiments/part2.toml) is committed yet."]
    # the goal sentences of part2_summary close the report (Conclusion); here the others, in
    # one paragraph of brief sentences (@tab:tests has their per-seed rates)
    shown = {best for best, _ in part2_goal_configs(main)}
    others = [rn_goal_sentence(cfg, m, rn_pooled(m), brief=True)
              for cfg, m in main.items() if cfg not in shown]  # fmt: skip
    out = [" ".join(others)] if others else []
    table = part2_compare_table(configs)
    if table:
        # the count only: the table's verdict column names each (page limit)
        txt = verdicts(
            "@tab:rn-compare compares configurations on the same start/goal pairs",
            table["rows"],
            None,
        )
        out.append(txt + " (its verdict column).")
    return out


def part2_summary(configs: dict[str, list[Run]]) -> list[str]:
    """For the conclusion: per goal, the brief goal sentence of the main configuration that
    reaches the most held-out goals, and part2's headline configuration's rate after it where
    that is another (the body's tables show every configuration on the same pairs)."""
    main = {c: m for c, m in configs.items() if rn_group(m[0]) == "main"}
    out = []
    for best, head in part2_goal_configs(main):
        pb, ph = rn_pooled(main[best]), rn_pooled(main[head])
        text = rn_goal_sentence(best, main[best], pb, brief=True)
        if best != head:
            n, k = len(ph["outcomes"]), ph["outcomes"].count("success")
            text = text[:-1] + esc(f" ({head}: {pct1(k / n)} of {n} pairs).")
        out.append(text)
    return out


def part2_goal_configs(main: dict[str, list[Run]]) -> list[tuple[str, str]]:
    """Per goal of RN_GOALS with an evaluated main configuration: (the one that reaches the most
    held-out goals, part2's headline configuration, else the first), the two alike where the
    headline one is not beaten."""
    out = []
    for key in RN_GOALS:
        cands = {c: rn_pooled(m) for c, m in main.items()
                 if (str(m[0].env.get("scenario")), str(m[0].env.get("mode"))) == key}  # fmt: skip
        cands = {c: p for c, p in cands.items() if p["outcomes"]}
        if not cands:
            continue
        rate = {c: p["outcomes"].count("success") / len(p["outcomes"]) for c, p in cands.items()}
        head = next((c for c in cands if main[c][0].campaign == "part2"), next(iter(cands)))
        best = max(rate, key=rate.get)
        out.append((best if rate[best] > rate[head] else head, head))
    return out


def robotnav_env_facts() -> dict:
    import robotnav_env.env as E

    return {
        "robot_radius": E.ROBOT_RADIUS,
        "wheel_base": E.WHEEL_BASE,
        "max_wheel": E.MAX_WHEEL_SPEED,
        "dt": E.DT,
        "goal_radius": E.GOAL_RADIUS,
        "distance_scale": E.DISTANCE_SCALE,
        "collision": E.COLLISION_REWARD,
        "goal": E.GOAL_REWARD,
        "max_steps": E.MAX_EPISODE_STEPS,
        "min_dist": E.MIN_START_GOAL_DISTANCE,
        "actions": "; ".join(f"({v:g} m/s, {w:+g} rad/s)" for v, w in E.DEFAULT_ACTIONS),
        "n_actions": len(E.DEFAULT_ACTIONS),
    }


# ----------------------------------------------------------------------------- figures
def levers900_curves(runs: list[Run]) -> dict | None:
    """What fig_levers900 draws: 'recipe' (the 900 recipe's completed static seeds' validation
    means interpolated on a common grid of env frames: 'x', 'mean', 'min', 'max', 'n'; None
    without such a seed) and 'levers' (per run of the levers campaign with a validation row:
    'label', 'x', 'y', 'stopped'); None where no lever run has validated yet."""

    def curve(r: Run) -> tuple[np.ndarray, np.ndarray] | None:
        rows = validation_rows(r)
        if not rows:
            return None
        return (np.array([float(v["frames"]) for v in rows]),
                np.array([float(v["mean"]) for v in rows]))  # fmt: skip

    levers = []
    for r in sorted((r for r in runs if r.campaign == R900_LEVERS_SPEC.stem), key=lambda r: r.name):
        c = curve(r)
        if c is None:
            continue
        label = r.path.name.replace("-double-continuous", "")
        if not r.completed:  # a snapshot (commit_finished --snapshot-every): it trains on
            still = str(r.meta.get("stop_reason") or "").startswith("snapshot")
            label += f" ({'snapshot' if still else 'stopped'} at {r.steps / max(r.budget, 1):.0%})"
        levers.append({"label": label, "x": c[0], "y": c[1], "stopped": not r.completed})
    if not levers:
        return None
    base = [c for r in runs if r.campaign == "part1_900" and r.completed
            and not r.env.get("randomize") and r.path.name.startswith("double-continuous-")
            for c in [curve(r)] if c]  # fmt: skip
    recipe = None
    if base:
        grid = np.linspace(max(x[0] for x, _ in base), min(x[-1] for x, _ in base), 200)
        ys = np.array([np.interp(grid, x, y) for x, y in base])
        recipe = {"x": grid, "mean": ys.mean(axis=0), "min": ys.min(axis=0),
                  "max": ys.max(axis=0), "n": len(base)}  # fmt: skip
    return {"recipe": recipe, "levers": levers}


def fig_levers900(runs: list[Run]) -> str | None:
    """Issue 13's levers as they learn (levers900_curves): each lever run's validation mean
    (10 tracks every 25,000 steps) against the 900 recipe's completed static seeds (their mean,
    with a min-max band), over env frames; a run stopped before its budget ends in a cross."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = levers900_curves(runs)
    if data is None:
        return None
    fig, ax = plt.subplots(figsize=(6.4, 2.7))
    rec = data["recipe"]
    if rec is not None:
        ax.plot(rec["x"], rec["mean"], color="k", lw=1.4,
                label=f"the recipe, {rec['n']} seeds (min–max band)")  # fmt: skip
        ax.fill_between(rec["x"], rec["min"], rec["max"], color="k", alpha=0.12)
    for c in data["levers"]:
        (line,) = ax.plot(c["x"], c["y"], lw=1.0, label=c["label"])
        if c["stopped"]:
            ax.plot([c["x"][-1]], [c["y"][-1]], "x", color=line.get_color(), ms=6)
    ax.set_xlabel("env frames (millions)")
    ax.xaxis.set_major_formatter(lambda v, _: f"{v / 1e6:.1f}")
    ax.set_ylabel("validation mean return", fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6.5, loc="lower right")
    return savefig(fig, "report_carracing_levers.png")


def savefig(fig, name: str) -> str:
    FIG.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(FIG / name, dpi=150, metadata={"Software": None})
    import matplotlib.pyplot as plt

    plt.close(fig)
    return f"figures/{name}"


def fig_curves(runs: list[Run]) -> str | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not runs:
        return None
    cells = group_cells(runs)
    controls = sorted({control_of(m[0]) for m in cells.values()})
    fig, axes = plt.subplots(
        1, len(controls), figsize=(5.2 * len(controls), 3.4), squeeze=False, sharey=True
    )
    for ax, ctrl in zip(axes[0], controls, strict=True):
        for cell, members in cells.items():
            if control_of(members[0]) != ctrl:
                continue
            curves = [
                (np.array([e["frames"] for e in r.episodes]), rolling(r.returns))
                for r in members
                if r.episodes
            ]
            end = min(c[0][-1] for c in curves)
            grid = np.linspace(0, end, 300)
            ys = np.array([np.interp(grid, x, y) for x, y in curves])
            label = cell.replace(f", {ctrl}", "")
            done = all(r.completed for r in members)
            label += "" if done else " (stopped early)"
            if len(members) > 1:
                label += f", {len(members)} seeds (min–max band)"
            (line,) = ax.plot(grid, ys.mean(axis=0), label=label, lw=1.2)
            if len(members) > 1:
                ax.fill_between(
                    grid, ys.min(axis=0), ys.max(axis=0), color=line.get_color(), alpha=0.2
                )
            if not done:
                ax.plot([end], [ys.mean(axis=0)[-1]], "x", color=line.get_color(), ms=7)
        ax.axhline(GOAL, color="k", ls="--", lw=0.8)
        ax.set_title(f"{ctrl} control", fontsize=9)
        ax.set_xlabel("env frames (thousands)")
        ax.xaxis.set_major_formatter(lambda x, _: f"{x / 1e3:.0f}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6.5, loc="lower right")
    axes[0][0].set_ylabel(f"training return, {WINDOW}-episode mean")
    return savefig(fig, "report_carracing_curves.png")


def fig_eval(runs: list[Run]) -> str | None:
    import matplotlib.pyplot as plt

    cells = group_cells(runs)
    items = []
    for cell, members in cells.items():  # the larger test set where a cell has it (@tab:eval)
        proto = "large" if eval_groups(members, "large", "best") else "brief"
        proto_txt = "large test set" if proto == "large" else "10 scenarios"
        for kind in ("static", "randomized"):
            g = eval_groups(members, proto, "best", kind)
            if g:
                items.append((cell, proto_txt, kind, estimate(g)))
    if not items:
        return None
    labels = list(dict.fromkeys(c for c, *_ in items))
    fig, ax = plt.subplots(figsize=(7.2, 0.6 + 0.4 * len(labels)))
    style = {
        ("10 scenarios", "static"): ("o", "tab:blue", -0.15),
        ("10 scenarios", "randomized"): ("s", "tab:orange", 0.15),
        ("large test set", "static"): ("o", "tab:green", -0.15),
        ("large test set", "randomized"): ("s", "tab:red", 0.15),
    }
    seen = set()
    for cell, proto_txt, kind, (m, lo, hi) in items:
        marker, color, dy = style[(proto_txt, kind)]
        y = labels.index(cell) + dy
        lab = f"{proto_txt}, {'random' if kind == 'randomized' else 'standard'} colours"
        ax.errorbar(
            [m],
            [y],
            xerr=[[m - lo], [hi - m]],
            fmt=marker,
            color=color,
            ms=4,
            capsize=2,
            lw=1,
            label=None if lab in seen else lab,
        )
        seen.add(lab)
    ax.set_yticks(range(len(labels)), [textwrap_label(c, 46) for c in labels], fontsize=6.5)
    ax.invert_yaxis()
    ax.axvline(GOAL, color="k", ls="--", lw=0.8)
    ax.set_xlabel("test return per episode (best snapshot): mean, 95 % bootstrap CI", fontsize=8)
    ax.grid(alpha=0.3, axis="x")
    ax.legend(fontsize=6.5, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=2, frameon=False)
    return savefig(fig, "report_carracing_eval.png")


def textwrap_label(s: str, width: int = 28) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(s, width))


def fig_epsilon(runs: list[Run]) -> str | None:
    """One line per distinct schedule (runs sharing one are named together), drawn up to the
    last logged step of the longest of those runs; dots: epsilon logged at episode ends."""
    import matplotlib.pyplot as plt

    from dqnlib.agent import linear_epsilon

    if not runs:
        return None
    sched: dict[tuple, list[Run]] = {}
    for r in runs:
        key = (
            r.dqn.get("eps_start", 1.0),
            r.dqn.get("eps_end", 0.05),
            r.dqn.get("eps_decay_steps", 0),
        )
        sched.setdefault(key, []).append(r)
    fig, ax = plt.subplots(figsize=(6.5, 2.4))
    for (s0, s1, n), members in sched.items():
        end = max(r.steps for r in members)
        xs = np.linspace(0, end, 400)
        camps: dict[str, int] = {}
        for r in members:  # a campaign's runs by count, a single run by name
            camps[r.campaign or r.name] = camps.get(r.campaign or r.name, 0) + 1
        names = ", ".join(c if c in {r.name for r in members} else
                          f"{c} ({k} run{'s' if k > 1 else ''})"
                          for c, k in camps.items())  # fmt: skip
        (line,) = ax.plot(
            xs,
            [linear_epsilon(int(x), s0, s1, n) for x in xs],
            lw=1.2,
            label=textwrap_label(f"{s0:g} → {s1:g} over {n:,} steps: {names}", 70),
        )
        r0 = members[0]
        ax.plot(
            [e["steps"] for e in r0.episodes],
            [e["epsilon"] for e in r0.episodes],
            ".",
            ms=2,
            color=line.get_color(),
        )
    ax.set_xlabel("agent step (each line ends at its runs' last logged step)")
    ax.set_ylabel("ε")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6.5)
    return savefig(fig, "report_carracing_epsilon.png")


def fig_rn_network(runs: list[Run]) -> str | None:
    import matplotlib.pyplot as plt

    from dqnlib.networks import build_qnet
    from dqnlib.plots import network_diagram

    shapes = {}
    for r in runs:
        shape = tuple(r.meta.get("obs_shape") or ())
        if len(shape) == 1:
            key = (
                shape,
                r.meta.get("n_actions"),
                tuple(r.dqn.get("hidden", ())),
                bool(r.dqn.get("dueling")),
            )
            shapes.setdefault(key, []).append(r)
    if not shapes:
        return None
    # two per row (page limit): each diagram keeps its single-column scale
    cols = min(2, len(shapes))
    rows = -(-len(shapes) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6 * cols, 1.45 * rows), squeeze=False)
    for ax in axes.flat[len(shapes) :]:
        ax.set_axis_off()
    for ax, ((shape, n_act, hidden, dueling), members) in zip(
        axes.flat, shapes.items(), strict=False
    ):
        net = build_qnet(shape, n_act, (), hidden, dueling)
        modes = sorted({str(r.env.get("mode")) for r in members})
        network_diagram(
            net, shape, title=f"{', '.join(modes)}: input {shape[0]}, {n_act} actions", ax=ax
        )
    return savefig(fig, "report_robotnav_network.png")


def figure(path: str | None, fallback: str) -> dict:
    ok = path is not None and (REPORT / path).is_file()
    return {"file": path if ok else None, "missing": None if ok else fallback}


def notebook_figure(name: str) -> dict:
    p = f"figures/{name}"
    return figure(
        p, f"{name} not generated yet: run the notebooks (python scripts/run_notebooks.py)"
    )


# ----------------------------------------------------------------------------- appendix
def throughput() -> dict[tuple, list[float]]:
    """(system, renderer, threads, same tracks) -> env frames/s of every training-throughput record
    in bench/results/train_throughput*.json (each a short DQN training run)."""
    out: dict[tuple, list[float]] = {}
    for f in sorted((ROOT / "bench" / "results").glob("train_throughput*.json")):
        data = load(f)
        recs = data.get("records", []) if isinstance(data, dict) else []
        for r in recs:
            if isinstance(r, dict) and "frames_per_s" in r and "system" in r:
                key = (
                    r["system"],
                    r.get("renderer", "?"),
                    r.get("threads"),
                    bool(r.get("same_tracks")),
                )
                out.setdefault(key, []).append(float(r["frames_per_s"]))
    return out


def bench_data() -> dict:
    base = ROOT / "bench" / "results"
    files = sorted(base.glob("*.json")) if base.is_dir() else []
    if not files:
        return {"text": "No benchmark results are committed yet.", "header": [], "rows": []}
    merged: dict[tuple, list[float]] = {}  # same tracks or not: the same work per frame
    for (system, renderer, threads, _same), v in throughput().items():
        merged.setdefault((system, renderer, threads), []).extend(v)
    systems = sorted({k[0] for k in merged})
    rows = []  # one row per (renderer, threads), the systems side by side
    for renderer, threads in sorted({k[1:] for k in merged}, key=str):
        row = [renderer, str(threads)]
        for system in systems:
            v = merged.get((system, renderer, threads))
            row += ([str(len(v)), fmt(float(np.median(v))), f"{fmt(min(v))}–{fmt(max(v))}"]
                    if v else ["–"] * 3)  # fmt: skip
        rows.append(row)
    header = ["renderer", "threads"]
    for system in systems:
        header += [f"{system}: runs", "median env frames/s", "range"]
    medians = "; ".join(  # the table's medians in one line (page limit): its rows stay in data
        f"{r[0]} renderer, {r[1]} thread{'' if r[1] == '1' else 's'}: "
        + " vs ".join(r[3 + 3 * i] for i in range(len(systems)))
        for r in rows
    )
    return {
        "header": header,
        "text": "dqnlib's throughput against Stable-Baselines3 (a 3,000-step DQN run on pixels, "
        f"the same settings, the runs' 2-core CPU), median env frames/s ({' vs '.join(systems)}): {medians} "
        f"(ranges, other tables: {code('bench/README.md')}, {len(files)} result files).",
        "rows": rows,
    }


def training_speed_line() -> str:
    """One README line: the measured training speed of dqnlib on this CPU (from bench/results)."""
    t = throughput()
    v = t.get(("dqnlib", "fast", 1, True)) or t.get(("dqnlib", "fast", 1, False))
    if not v:
        return "Training speed: no throughput benchmark is committed yet."
    fps = float(np.median(v))
    per100k = 100_000 * 4 / fps / 60  # action repeat 4: 4 env frames per agent step
    return (
        f"Training speed on the 2-core CPU (median of {len(v)} benchmark runs, dqnlib, fast "
        f"renderer, 1 torch thread, `bench/results/train_throughput*.json`): {fps:.0f} env "
        f"frames/s, so about {per100k:.0f} min per 100,000 agent steps at action repeat 4."
    ) + campaign_speed_text()


def campaign_speed_text() -> str:
    """The Part I campaign's own speed: env frames over training wall time of its finished
    runs (validation included, test evaluation not; a run's wall time includes any time it
    shared the CPU with another training or was paused)."""
    done = [r for r in discover("carracing") if r.campaign == "part1" and r.completed]
    wall = sum(r.wall_s() for r in done)
    if not done or wall <= 0:
        return ""
    frames = sum(r.frames for r in done)
    return (
        f" The campaign's {len(done)} finished runs: {frames:,} env frames in "
        f"{wall / 3600:.1f} h of training, {frames / wall:.0f} env frames/s (validation "
        "included; a run's wall time includes time shared with another training or paused)."
    )


# ----------------------------------------------------------------------------- README table
README_BEGIN = "<!-- results-table:begin (generated by report/build_report.py; do not edit) -->"
README_END = "<!-- results-table:end -->"


def readme_cells(runs: list[Run]) -> dict[str, list[Run]]:
    """The README's Part I rows: a campaign's seeds of one configuration share a row (keyed by
    ``campaign/name-without-seed``), so each value of a study's factor is a row of its own; a
    run outside a campaign is its own row."""
    cells: dict[str, list[Run]] = {}
    for r in runs:
        cells.setdefault(f"{r.campaign}/{cell_prefix(r)}" if r.campaign else r.name, []).append(r)
    return cells


def car_test_txt(members: list[Run]) -> str:
    """A Part I row's test result: the best policies' mean return per test colour with its 95 %
    CI (the larger test set where a run has it, else the 10 scenarios), and the track counts."""
    large = any(("large", "best") in carracing_evals(m) for m in members)
    proto = "large" if large else "brief"
    parts, counts = [], []
    for kind, word in (("static", "standard"), ("randomized", "random colours")):
        g = eval_groups(members, proto, "best", kind)
        if g:
            parts.append(f"{ci_txt(estimate(g))} {word}")
            counts.append(str(sum(map(len, g))))
    if not parts:
        return "not evaluated"
    tested = [m for m in members if (proto, "best") in carracing_evals(m)]
    n = len(tested)
    which = f", {n} seeds" if n > 1 else ""
    if len(members) > 1 and n < len(members):
        which = f", seed{'s' if n > 1 else ''} {', '.join(str(m.seed) for m in tested)} only"
    return f"{'; '.join(parts)} ({' + '.join(counts)} tracks{which})"


def train_txt(members: list[Run]) -> str:
    """A row's best 20-episode training mean: the run's own, or for seeds the mean over the
    seeds with each seed's own (a stopped seed's marked), so a stopped seed cannot hide in it.

    >>> class R:
    ...     def __init__(self, seed, b, done): self.seed, self._b, self.completed = seed, b, done
    ...     def best20(self): return self._b
    >>> train_txt([R(0, 870.4, True)])
    '870'
    >>> train_txt([R(0, 870.4, True), R(1, 860.0, False)])
    '865 (s0 870; s1 860 stopped)'
    """
    mean = fmt(float(np.mean([m.best20() for m in members])))
    if len(members) == 1:
        return mean
    seeds = "; ".join(
        f"s{m.seed} {fmt(m.best20())}{'' if m.completed else ' stopped'}" for m in members
    )
    return f"{mean} ({seeds})"


def short_episodes_txt(members: list[Run]) -> str:
    """A note for rows whose training episodes end early by a training-only stop that the
    evaluation never uses (``tile_skip_stop``): their training returns are of part-laps, not
    comparable with other rows' or with their own test.

    >>> class R:
    ...     def __init__(self, env): self.env = env
    >>> short_episodes_txt([R({}), R({"tile_skip_stop": True})])
    ' (part-laps: training episodes end at a skipped tile)'
    >>> short_episodes_txt([R({"tile_skip_stop": False})])
    ''
    """
    if any(m.env.get("tile_skip_stop") for m in members):
        return " (part-laps: training episodes end at a skipped tile)"
    return ""


def readme_goals() -> str:
    """The README's headline above its table: issue 13's two goals, each verdict as the
    report's conclusion gives it (pooled over the adopted recipe's completed seeds)."""
    cells = group_cells([r for r in discover("carracing") if not is_study(r)])
    sentences = goal900_sentences(cells, scale=False, ref="")
    if not sentences:
        return ""
    head = "**The 900 goals** (the report's section \"Towards 900\" gives each one's caveats):"
    return "\n".join([head, "", *(f"- {t}" for t in sentences), "", ""]).replace("−", "-")


def readme_table() -> str:
    """The README's results table: one row per committed run, from results/, under the
    issue-13 goal verdicts (readme_goals)."""
    lines = [
        "| part | run | method / observation | steps of budget | best 20-ep train | test result [95 % CI] | wall min |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, members in readme_cells(discover("carracing")).items():
        r = members[0]
        planned = car_planned(members)
        if planned == 1:
            name, steps = f"`{r.name}`", budget_txt(r)
        else:
            done = sum(m.completed for m in members)
            closed = car_closed(members)
            shut = (f", seed{'s' if len(closed) > 1 else ''} {', '.join(map(str, closed))} "
                    "closed before the budget") if closed else ""  # fmt: skip
            name = f"`{key}-s*` ({done} of {planned} seeds done{shut})"
            steps = seeds_budget_txt(members)
        lines.append(
            f"| I | {name} | {METHOD_NAMES[r.method]}, {control_of(r)}, {colours_of(r)} | "
            f"{steps} | {train_txt(members)}{short_episodes_txt(members)} | "
            f"{car_test_txt(members)} | {sum(m.wall_s() for m in members) / 60:.0f} |"
        )
    for cfg, members in rn_configs(discover("robotnav")).items():
        r = members[0]
        p = rn_pooled(members)
        res = "not evaluated"
        if p["outcomes"]:
            res = f"{rn_rate_txt(p['outcomes'])} success on {len(p['outcomes'])} start/goal pairs"
            if p["stopped"]:
                res += " (a run that stopped early)"
        done = [m for m in members if m.completed]
        if rn_planned(members) == 1:
            steps, name = budget_txt(r), f"`{r.name}`"
        else:
            name = f"`{cfg}-s*` ({len(done)} of {rn_planned(members)} seeds done)"
            steps = seeds_budget_txt(members)
        lines.append(
            f"| II | {name} | {METHOD_NAMES[r.method]}, {r.env.get('scenario')}, {r.env.get('mode')} | "
            f"{steps} | {fmt(float(np.mean([m.best20() for m in members])))} | {res} | "
            f"{sum(m.wall_s() for m in members) / 60:.1f} |"
        )
    lines += ["", training_speed_line()]
    return readme_goals() + "\n".join(lines).replace("−", "-")


TIMES_BEGIN = "<!-- run-times:begin (generated by report/build_report.py; do not edit) -->"
TIMES_END = "<!-- run-times:end -->"
TIMES_FILE = ROOT / "bench" / "results" / "readme_commands.json"
IDLE_CORES = 0.2
"""A timing counts as 'idle' when other processes kept fewer cores than this busy meanwhile."""


def duration(seconds: float) -> str:
    """'45 s', '1 min 20 s', '12 min'.

    >>> duration(44.6), duration(80.2), duration(289.1), duration(725)
    ('45 s', '1 min 20 s', '4 min 49 s', '12 min')
    """
    s = round(seconds)
    if s < 60:
        return f"{s} s"
    m, s = divmod(s, 60)
    return f"{m} min" if m >= 10 or s == 0 else f"{m} min {s} s"


def run_times_text(records: list[dict] | None = None) -> str:
    """The README's run-time lines for its two commands, from bench/readme_commands.py's
    records: per command the latest timing on an idle machine and the latest beside other
    work (other processes' busy cores given), each with its date and commit."""
    if records is None:
        records = load(TIMES_FILE)
    records = [r for r in records or [] if isinstance(r, dict) and r.get("returncode") == 0]

    def latest(job: str, idle: bool) -> dict | None:
        rs = [r for r in records if r.get("job") == job
              and (r.get("other_cores", 0) < IDLE_CORES) == idle]  # fmt: skip
        return rs[-1] if rs else None

    # the test count of the newest green run heads the line; an older timing names its own
    tests_runs = [r for r in records if r.get("job") == "tests"]
    n_now = tests_runs[-1].get("passed") if tests_runs else None

    def when(r: dict) -> str:
        n = r.get("passed")
        count = f"{n} tests, " if r.get("job") == "tests" and n is not None and n != n_now else ""
        return f"{count}{r.get('date', '?')}, commit {str(r.get('commit', '?'))[:7]}"

    def busy(r: dict | None, what: str) -> str:
        if r is None:
            return ""
        return (f"; {duration(r[what])} while other processes kept {r['other_cores']:.1f} of the "
                f"{r.get('cores', '?')} cores busy ({when(r)})")  # fmt: skip

    lines = []
    m_idle, m_busy = latest("main", True), latest("main", False)
    main = "**Main job** (`python scripts/run_notebooks.py`, after setup: both notebooks, then "
    main += "the report and the README table): "
    if m_idle or m_busy:
        if m_idle:
            main += (f"{duration(m_idle['wall_s'])} on an idle machine (CPU time "
                     f"{duration(m_idle['cpu_s'])}; {when(m_idle)})")  # fmt: skip
        else:
            main += "no idle timing yet"
        main += busy(m_busy, "wall_s") + ". A second run leaves `git status` unchanged."
    else:
        main += "not timed yet."
    lines.append(main)
    t_idle, t_busy = latest("tests", True), latest("tests", False)
    ref = t_idle or t_busy
    tests = "**Tests** (`.ci/run` on a fresh clone: setup, ruff and `pytest`"
    tests += f", {n_now} tests" if n_now is not None else ""
    tests += " incl. both notebooks, the PDF builds and the Ray engine): "
    if ref:
        if t_idle:
            tests += (f"pytest took {duration(t_idle['pytest_s'])} on an idle machine, "
                      f"{duration(t_idle['wall_s'])} with the setup ({when(t_idle)})")  # fmt: skip
        else:
            tests += "no idle timing yet"
        tests += busy(t_busy, "wall_s").replace("; ", "; the whole run ", 1) + "."
    else:
        tests += "not timed yet."
    lines.append(tests)
    lines.append(
        "**Training**: the throughput line under the results table above (from "
        "`bench/results/`); each run's own wall time is the table's last column (it includes "
        "any time a run was paused)."
    )
    out = [f"- {ln}" for ln in lines]
    out.append("")
    out.append(
        "Timed by `bench/readme_commands.py` (records in `bench/results/readme_commands.json`: "
        "wall and CPU time, other processes' load, date, commit)."
    )
    return "\n".join(out)


def _between(text: str, begin: str, end: str, body: str, what: str) -> str:
    if begin not in text or end not in text:
        raise ValueError(f"README.md has no {what} markers")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    return f"{head}{begin}\n{body}\n{end}{tail}"


def readme_with_table(text: str) -> str:
    text = _between(text, README_BEGIN, README_END, readme_table(), "results-table")
    return _between(text, TIMES_BEGIN, TIMES_END, run_times_text(), "run-times")


def update_readme() -> bool:
    path = ROOT / "README.md"
    text = path.read_text()
    new = readme_with_table(text)
    if new != text:
        path.write_text(new)
        return True
    return False


# ----------------------------------------------------------------------------- build
def pending_text(specs: list[Path] | None = None) -> str:
    """For the conclusion: per campaign spec in experiments/ with runs still to come, how many
    of the runs it trains are done (trained and evaluated, in RESULTS: with --committed, the
    committed ones)."""
    from dqnlib.campaign import parse_spec, run_state

    parts = []
    for spec in specs if specs is not None else sorted((ROOT / "experiments").glob("*.toml")):
        try:
            c = parse_spec(spec, results=RESULTS)
        except (OSError, ValueError) as e:
            parts.append(f"{code(spec.name)} unreadable ({esc(str(e))})")
            continue
        own = [r for r in c.runs if c.trains(r)]
        done = sum(run_state(c, r)[0] == "done" for r in own)
        if done < len(own):
            parts.append(f"{code(spec.name)}: {done} of {len(own)} runs done")
    if not parts:
        return "Every run that the campaign specs in `experiments/` plan is committed."
    return "Runs still to come: " + "; ".join(parts) + "."  # the sections they fill say so


def build_data() -> dict:
    car = [r for r in discover("carracing") if not is_study(r)]
    rn = discover("robotnav")
    data = {
        "p1": part1_data(),
        "p2": part2_data(),
        "pending": pending_text(),
        "bench": bench_data(),
        "fig": {
            "car_network": notebook_figure("carracing_network.png"),
            "car_obs": notebook_figure("carracing_observation.png"),
            "car_curves": figure(fig_curves(car), "no CarRacing run committed yet"),
            "car_eval": figure(fig_eval(car), "no CarRacing run evaluated yet"),
            "car_eps": figure(fig_epsilon(car), "no CarRacing run committed yet"),
            "car_q": figure(fig_q_estimates(car), "no run logs Q estimates yet"),
            "car_campaign": figure(fig_campaign_curves(car), "no campaign run logs validation yet"),
            "car_levers": figure(
                fig_levers900(discover("carracing")), "no lever run has validated yet"
            ),
            "rn_network": figure(fig_rn_network(rn), "no robot run committed yet"),
            "rn_scenarios": notebook_figure("robotnav_scenarios.png"),
            "rn_curves": notebook_figure("robotnav_learning_curves.png"),
            "rn_traj": notebook_figure("robotnav_trajectories.png"),
            "rn_levers": notebook_figure("robotnav_levers.png"),
        },
    }
    return data


def figure_files(data: dict) -> list[str]:
    return [f["file"] for f in data["fig"].values() if f["file"]]


def compile_pdf(out: Path | None = None, data: dict | None = None) -> Path:
    """report.typ -> PDF; ``data`` (else report/data.json) is handed to the template directly."""
    import typst

    out = out or REPORT / "report.pdf"
    inputs = {"data": json.dumps(data)} if data is not None else {}
    typst.compile(
        str(REPORT / "report.typ"),
        output=str(out),
        root=str(REPORT),  # the template and its figures; a copy of report/ builds alone
        ignore_system_fonts=True,  # only the wheel's fonts: the same PDF on every machine
        sys_inputs=inputs,
    )
    return out


def main(argv: list[str] | None = None) -> int:
    argv = argv or []
    set_committed("--committed" in argv)  # runs as committed (e.g. one training right now)
    data = build_data()
    text = json.dumps(data, indent=1, ensure_ascii=False) + "\n"
    path = REPORT / "data.json"
    if not path.is_file() or path.read_text() != text:
        path.write_text(text)
        print("wrote report/data.json")
    pdf = compile_pdf()
    from pypdf import PdfReader

    print(f"wrote {pdf.relative_to(ROOT)} ({len(PdfReader(pdf).pages)} pages)")
    if update_readme():
        print("updated the README results table")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
