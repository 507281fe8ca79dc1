"""The runs on disk: one Run per run directory under results/<part>/, and how the report
groups and labels them (cells of seeds, budgets, resumes, the seeds a campaign plans)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dqnlib.analysis import inexact_resumes
from dqnlib.naming import seed_group

from .context import ROOT, Context
from .goals import ADOPTED, WINDOW
from .text import load

METHOD_NAMES = {
    "dqn": "DQN",
    "double": "Double DQN",
    "dueling": "Dueling DQN",
    "double_dueling": "Double Dueling DQN",
}


def read_episodes(run: Path) -> list[dict]:
    """A run's episodes.csv rows, [] where it is missing or unreadable."""
    from dqnlib.runs import read_episodes as _read

    try:
        return _read(run)
    except (FileNotFoundError, ValueError, KeyError):
        return []


def rolling(values, window: int = WINDOW) -> np.ndarray:
    """The rolling mean over ``window`` episodes (the brief's training curve)."""
    from dqnlib.runs import rolling_mean

    return rolling_mean(values, window)


@dataclass
class Run:
    """A run directory: its config.json (``meta``), episodes.csv and eval*.json files; named
    by its path under ``results``/<part>/."""

    path: Path
    part: str
    meta: dict
    episodes: list[dict]
    evals: dict[str, dict] = field(default_factory=dict)
    results: Path = ROOT / "results"

    @property
    def name(self) -> str:
        return self.path.relative_to(self.results / self.part).as_posix()

    @property
    def campaign(self) -> str:
        parent = self.path.parent.relative_to(self.results / self.part).as_posix()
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


def discover(ctx: Context, part: str) -> list[Run]:
    """Every run directory under ``ctx.results``/<part>/ (any depth), sorted by its relative
    path; with ``ctx.committed_only`` the ones git tracks."""
    base = ctx.results / part
    runs = []
    if not base.is_dir():
        return runs
    configs = sorted(base.rglob("config.json"))
    if ctx.committed_only:
        keep = ctx.tracked(configs)
        configs = [c for c in configs if c.resolve() in keep]
    for cfg in configs:
        d = cfg.parent
        if not (d / "episodes.csv").is_file():
            continue
        meta = load(cfg) or {}
        evals = {p.name: e for p in sorted(d.glob("eval*.json")) if (e := load(p)) is not None}
        runs.append(Run(d, part, meta, read_episodes(d), evals, ctx.results))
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
    """A run's steps against its budget: complete (with its inexact resumes), or the share it
    stopped at (or, for a snapshot, is training on at)."""
    inexact = inexact_resumes_txt(run)
    if run.completed:
        return f"{run.steps:,} (complete{'; ' + inexact if inexact else ''})"
    share = budget_share(run)
    # a snapshot (scripts/commit_finished.py --snapshot-every): committed while it trained on
    still = str(run.meta.get("stop_reason") or "").startswith("snapshot")
    return (
        f"{run.steps:,} of {run.budget:,}: "
        + (f"at {share:.0%}, still training" if still else f"stopped at {share:.0%}")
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
        return "interrupted at " + ", ".join(f"{int(r.get('step', 0)):,}" for r in rs)
    what = {"refilled": "with an empty replay memory", "restart": "from step 0"}

    def how(r: dict) -> str:  # "from": "model.pt": its checkpoint was gone (a fresh clone)
        if r.get("from") == "model.pt":
            return "from its saved weights, fresh optimizer and replay memory"
        return what[r["replay"]]

    return "interrupted and continued " + ", ".join(
        f"at {int(r.get('step', 0)):,} ({how(r)})" for r in rs
    )


def stopped_brief(run: Run) -> str:
    """A stopped, tested run's label in a table cell: its share of the budget and how many of
    its resumes were inexact (inexact_resumes_txt names them)."""
    n = len(inexact_resumes(run.meta))
    return (f"stopped at {budget_share(run):.0%}"
            + (f", {n} interruption{'s' * (n > 1)}" if n else "")
            + ", tested as it stopped")  # fmt: skip


def control_of(run: Run) -> str:
    """The control mode: discrete, or continuous through its action set."""
    env = run.env
    if env.get("continuous"):
        return f"continuous ({env.get('action_set') or 'basic5'})"
    return "discrete"


def colours_of(run: Run) -> str:
    """The training colours, and RGB frames where the run does not see gray ones."""
    kind = "random colours" if run.env.get("randomize") else "standard colours"
    return (kind + (", RGB frames" if run.env.get("grayscale") is False else "")
            + (", tile-skip stop" if run.env.get("tile_skip_stop") else ""))  # fmt: skip


def cell_of(run: Run) -> str:
    """The (method, control, training colours) a run belongs to; seeds of a cell are pooled."""
    label = f"{METHOD_NAMES[run.method]}, {control_of(run)}, {colours_of(run)}"
    return f"{label} [{run.campaign}]" if run.campaign else label


def group_cells(runs: list[Run]) -> dict[str, list[Run]]:
    """cell_of -> its runs (the seeds pooled in one cell), in the order of ``runs``."""
    cells: dict[str, list[Run]] = {}
    for r in runs:
        cells.setdefault(cell_of(r), []).append(r)
    return cells


def cell_label(cell: str, members: list[Run]) -> str:
    """A cell's name in a table, marked when one of its runs stopped before its budget."""
    return cell + ("" if all(r.completed for r in members) else " (stopped early)")


def is_headline(run: Run) -> bool:
    """A run of a recipe goals.toml adopts as a best agent (``[carracing.adopted.*]``: its
    campaign and run-name prefix up to the seed): reported like the main runs, in every table
    and figure, though a levers campaign trained it."""
    return any(
        run.campaign == a["campaign"]
        and run.path.name.startswith(a["prefix"])
        and run.path.name[len(a["prefix"]) :].isdigit()
        for a in ADOPTED.values()
    )


def is_study(run: Run) -> bool:
    """A run that varies one factor around a baseline (a study's or a levers campaign's
    ``<factor>=<value>-...`` run), or any run of a study campaign: never pooled with the main
    runs of its method and mode. A best agent's runs (is_headline) are not study runs."""
    if is_headline(run):
        return False
    return "=" in run.path.name or any(
        w in run.campaign.lower() for w in ("study", "sweep", "hparam", "ablation")
    )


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
    """Per run evaluated under (``proto``, ``policy``): its test returns of ``kind`` (static,
    randomized, or all: both)."""
    groups = []
    for r in runs:
        ev = carracing_evals(r).get((proto, policy))
        if ev:
            if kind == "all":
                groups.append(ev["static"]["returns"] + ev["randomized"]["returns"])
            else:
                groups.append(ev[kind]["returns"])
    return groups


def validation_rows(run: Run) -> list[dict]:
    """A run's validation.csv rows, [] where it has none."""
    path = run.path / "validation.csv"
    if not path.is_file():
        return []
    from dqnlib.runs import read_episodes as _read

    try:
        return _read(path)
    except (ValueError, KeyError):
        return []


def cell_prefix(run: Run) -> str:
    """A campaign run's name without its seed: ``dqn-discrete-s1`` -> ``dqn-discrete``."""
    return seed_group(run.path.name)[0]


def frozen_campaign(run: Run):
    """The campaign of a run's dir from the frozen spec beside it, or None (none, unreadable)."""
    from dqnlib.campaign import parse_spec

    d = run.path.parent
    spec = next((p for p in (d / "spec.toml", d / "spec.json") if p.exists()), None)
    if spec is None:
        return None
    try:
        return parse_spec(spec, results=run.results)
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
    planned = sum(seed_group(x.name)[0] == mine and c.trains(x) for x in c.runs)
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
