"""A campaign: many training runs described by one spec file, run idempotently.

``python -m dqnlib campaign experiments/part1_matrix.toml`` trains every run of the spec into
``results/<part>/<campaign>/<run>/``, validates during training, evaluates at the end, and can be
re-run at any time: finished runs are skipped, a run cut off half-way resumes from its
checkpoint (in a fresh clone without it, from its committed files; see dqnlib.runs), a trained
run without its evaluation gets evaluated. A summary table prints what is
done, running (another process holds its lock) and left.

A spec (TOML or JSON) holds the shared settings and the grid::

    name = "part1"                  # results/carracing/part1/
    env = "carracing"
    steps = 125_000                 # budget per run, in agent steps
    methods = ["dqn", "double", "dueling", "double_dueling"]
    seeds = [0, 1, 2]
    # main_modes = ["discrete"]     # optional: the main runs' modes (default: all of them)
    [dqn]                           # DQNConfig fields shared by every run
    lr = 2e-4
    [env_settings]                  # make_carracing settings shared by every run (training)
    early_stop_patience = 25
    [modes.discrete]                # one env variant per mode
    continuous = false
    [modes.continuous]
    continuous = true
    action_set = "basic5"
    [validation]                    # greedy episodes on fixed validation tracks
    every = 12_500
    tracks = 5
    [test]                          # after training, on test tracks (never seen before)
    per_kind = [5, 50]              # eval.json (the brief's 10) and eval_100.json
    [[extra]]                       # more runs: a name, its method/mode/seeds, overrides
    name = "randomized"
    methods = ["double_dueling"]
    modes = ["continuous"]
    env_settings = { randomize = true }

Runs are named by their settings, ``<method>-<mode>-s<seed>`` (extras prefix their name), never
by a counter, so a rerun finds its directory. They go seed by seed: all cells of seed 0 first,
so a campaign cut short still covers every cell.

A study varies one factor at a time around a baseline, the spec's main runs::

    baseline = "part1"              # optional: the main runs are results/<part>/part1/<run>,
                                    # trained by that campaign, reused here and never retrained
    [[vary]]                        # one factor: its values, each a run per method/mode/seed
    factor = "gamma"                # -> gamma=0.95-double_dueling-continuous-s0, ...
    dqn = { gamma = [0.95, 0.999] }
    [[vary]]
    factor = "network"
    labels = ["nature", "deep_head"]   # needed when a value is not a number, word or bool
    [vary.dqn]                      # several keys vary together: lists of the same length
    conv = [[[32, 8, 4], [64, 4, 2], [64, 3, 1]], [[16, 8, 4], [32, 4, 2]]]
    hidden = [[512], [512, 256]]
    [[vary]]
    factor = "frame_stack"
    env_settings = { frame_stack = [1, 2] }
    # steps = [..] may vary too (per value), e.g. to hold env frames fixed
    # seeds = [0, 1]                # optional: this factor's seeds (default: the main runs');
    #                               # seeds beyond the main runs' take their settings

A run that cannot go on (its checkpoint is lost, say) is closed before its budget: named in
``[closed]`` with the reason, it is evaluated as it stopped and then counts as done; its
config.json keeps ``completed: false`` and ``steps_done``, so every table labels it stopped::

    [closed]
    "double-continuous-s0" = "its checkpoint was lost; evaluated as it stopped"

A baseline in another campaign must have the same settings (DQNConfig, env, steps,
validation and test), checked against that campaign's frozen spec when it exists and against
each run's config.json; a mismatch is an error, never a silent comparison of unlike runs. A
vary value equal to the baseline's own setting is an error too (the baseline has those runs).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from dataclasses import dataclass, field, replace
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

from .config import PRESETS, DQNConfig, preset

SPEC_KEYS = {"name", "env", "steps", "methods", "seeds", "dqn", "env_settings", "modes",
             "main_modes", "validation", "test", "extra", "part", "checkpoint_every",
             "description", "baseline", "vary", "closed"}  # fmt: skip
EXTRA_KEYS = {"name", "methods", "modes", "seeds", "dqn", "env_settings", "steps"}
VARY_KEYS = {"factor", "dqn", "env_settings", "steps", "labels", "seeds"}
LABEL_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._+-")


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: where it goes and everything that makes it."""

    name: str
    method: str
    mode: str
    seed: int
    dqn: dict[str, Any]
    env: dict[str, Any]  # the env_config saved with the run (has 'name')
    steps: int
    group: str = "main"
    factor: str | None = None  # a study's vary run: its factor and value label
    label: str | None = None
    root: Path | None = None  # where the run dir lives if not the campaign's root (a baseline)


@dataclass(frozen=True)
class Factor:
    """One ``[[vary]]`` entry of a study: the settings of each value, and the baseline's."""

    name: str
    labels: list[str]
    settings: list[dict[str, Any]]  # per value: {"dqn.gamma": 0.95, "steps": ...}
    baseline_label: str
    baseline_setting: dict[str, Any]

    def numeric(self) -> bool:
        """One key whose values (and the baseline's) are all numbers: a numeric x axis."""
        rows = [*self.settings, self.baseline_setting]
        return len(self.baseline_setting) == 1 and all(
            isinstance(v, int | float) and not isinstance(v, bool) for r in rows for v in r.values()
        )


@dataclass
class Campaign:
    """A parsed, validated spec."""

    name: str
    root: Path
    runs: list[RunSpec]
    validation: dict[str, Any] = field(default_factory=dict)
    test_per_kind: list[int] = field(default_factory=lambda: [5])
    test_pairs: int | None = None  # robotnav: held-out start/goal pairs of eval.json
    checkpoint_every: int = 10_000
    spec_path: Path | None = None
    baseline: str | None = None  # the campaign whose dir holds the main (baseline) runs
    factors: list[Factor] = field(default_factory=list)
    closed: dict[str, str] = field(default_factory=dict)  # run name -> why it stopped early

    def run_dir(self, run: RunSpec) -> Path:
        """The run's directory (a reused baseline's lives in its own campaign)."""
        return (run.root if run.root is not None else self.root) / run.name

    def eval_files(self) -> list[str]:
        """The test evaluation files every finished run has."""
        if self.test_pairs is not None:
            return ["eval.json"]
        return [eval_file(n) for n in self.test_per_kind]

    def trains(self, run: RunSpec) -> bool:
        """False for a baseline run that another campaign trains."""
        return run.root is None


def _load(path: Path) -> dict[str, Any]:
    if not path.exists():
        raise FileNotFoundError(f"campaign spec {path} does not exist")
    text = path.read_text()
    if path.suffix == ".json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}: not valid JSON ({e})") from None
    if path.suffix != ".toml":
        raise ValueError(f"{path}: a campaign spec is a .toml or .json file")
    try:
        import tomllib
    except ImportError:  # Python 3.10
        try:
            import tomli as tomllib
        except ImportError:
            raise ValueError(
                f"{path}: reading TOML on Python 3.10 needs `pip install tomli`"
            ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not valid TOML ({e})") from None


def _word(value: Any) -> bool:
    """A name that can be a folder: letters, digits, - and _ (no path separators, no ..)."""
    return isinstance(value, str) and value.replace("_", "").replace("-", "").isalnum()


def _table(spec: dict, key: str, where: str) -> dict[str, Any]:
    """``spec[key]`` (a copy), which must be a table when present; {} when absent."""
    v = spec.get(key, {})
    if not isinstance(v, dict):
        raise ValueError(f"{where}: {key} = {v!r} must be a table of settings, e.g. [{key}]")
    return dict(v)


def _positive_int(table: dict, key: str, where: str, default: int | None = None) -> int | None:
    """``table[key]`` (or ``default``), an integer >= 1 (not a bool)."""
    v = table.get(key, default)
    if v is None and default is None:
        return None
    if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
        raise ValueError(f"{where}: {key}={v!r} must be an integer >= 1")
    return v


def _int_list(spec: dict, key: str, where: str) -> list[int]:
    v = spec.get(key)
    if not (isinstance(v, list) and v and all(isinstance(x, int) and x >= 0 for x in v)):
        raise ValueError(f"{where}: {key}={v!r} must be a non-empty list of integers >= 0")
    return v


def parse_spec(path: str | Path, results: str | Path = "results") -> Campaign:
    """Read and check a spec; every run's DQNConfig and env settings are validated here, so a
    typo fails before hours of training, naming the key and what is allowed."""
    path = Path(path)
    spec = _load(path)
    where = str(path)
    unknown = sorted(set(spec) - SPEC_KEYS)
    if unknown:
        raise ValueError(f"{where}: unknown keys {unknown}; allowed: {sorted(SPEC_KEYS)}")
    name = spec.get("name")
    if not _word(name):
        raise ValueError(f"{where}: name={name!r} must be a word (letters, digits, - and _)")
    env_name = spec.get("env", "carracing")
    from .envs import check_env_name

    try:
        check_env_name(env_name)
    except ValueError as e:
        raise ValueError(f"{where}: env: {e}") from None
    steps = spec.get("steps")
    if not (isinstance(steps, int) and not isinstance(steps, bool) and steps >= 1):
        raise ValueError(f"{where}: steps={steps!r} must be an integer >= 1 (agent steps)")
    modes = spec.get("modes", {"default": {}})
    if not (isinstance(modes, dict) and modes and all(isinstance(m, dict) for m in modes.values())):
        raise ValueError(f"{where}: modes must be a table of tables, e.g. [modes.discrete]")
    shared_dqn = _table(spec, "dqn", where)
    shared_env = _table(spec, "env_settings", where)
    # The main group (top-level methods and seeds, every mode); a spec of extras only has none.
    has_main = "methods" in spec or "seeds" in spec or not spec.get("extra")
    main = {"name": None, **{k: spec[k] for k in ("methods", "seeds") if k in spec}}
    if "main_modes" in spec:  # the main runs use only these modes (extras may use the others)
        main["modes"] = spec["main_modes"]
        if not (isinstance(main["modes"], list) and main["modes"]):
            raise ValueError(f"{where}: main_modes={main['modes']!r} must be a non-empty list")
    groups = [main]
    groups = groups if has_main else []
    if not isinstance(spec.get("extra", []), list):
        raise ValueError(f"{where}: extra must be a list of tables ([[extra]] entries)")
    for i, extra in enumerate(spec.get("extra", [])):
        if not isinstance(extra, dict):
            raise ValueError(f"{where}: extra[{i}] = {extra!r} must be a table ([[extra]])")
        bad = sorted(set(extra) - EXTRA_KEYS)
        if bad or "name" not in extra:
            raise ValueError(
                f"{where}: extra[{i}] needs a 'name' and only {sorted(EXTRA_KEYS)}; got {bad}"
            )
        if not _word(extra["name"]):
            raise ValueError(
                f"{where}: extra[{i}] name={extra['name']!r} must be a word (letters, digits, "
                "- and _): it starts the names of the run folders"
            )
        ewhere = f"{where} extra {extra['name']!r}"
        extra = {**extra, "dqn": _table(extra, "dqn", ewhere),
                 "env_settings": _table(extra, "env_settings", ewhere)}  # fmt: skip
        if "steps" in extra:
            _positive_int(extra, "steps", ewhere)
        groups.append(extra)
    runs: list[RunSpec] = []
    for g in groups:
        gwhere = where if g["name"] is None else f"{where} extra {g['name']!r}"
        methods = g.get("methods", spec.get("methods"))
        if not (isinstance(methods, list) and methods):
            raise ValueError(f"{gwhere}: methods must be a non-empty list of {list(PRESETS)}")
        for m in methods:
            if m not in PRESETS:
                raise ValueError(f"{gwhere}: unknown method {m!r}; valid: {list(PRESETS)}")
        seeds = _int_list({"seeds": g.get("seeds", spec.get("seeds"))}, "seeds", gwhere)
        mode_names = g.get("modes", list(modes))
        for m in mode_names:
            if m not in modes:
                raise ValueError(f"{gwhere}: unknown mode {m!r}; the spec has {list(modes)}")
        g_steps = g.get("steps", steps)
        for seed in seeds:
            for mode in mode_names:
                for method in methods:
                    dqn = {**shared_dqn, **g.get("dqn", {}), "seed": seed}
                    env = {
                        "name": env_name,
                        **shared_env,
                        **modes[mode],
                        **g.get("env_settings", {}),
                    }
                    run_name = f"{method}-{mode}-s{seed}"
                    if g["name"] is not None:
                        run_name = f"{g['name']}-{run_name}"
                    try:
                        preset(method, **dqn)
                    except (TypeError, ValueError) as e:
                        raise ValueError(f"{gwhere}, run {run_name}: {e}") from None
                    runs.append(RunSpec(run_name, method, mode, seed, dqn, env, g_steps,
                                        g["name"] or "main"))  # fmt: skip
    # Seed by seed across the main group and the extras (a stable sort: each group's order
    # within a seed stays), so a campaign cut short has seed 0 of every cell, extras included.
    runs.sort(key=lambda r: r.seed)
    main_runs = [r for r in runs if r.group == "main"]
    factors, vary_runs = _parse_vary(spec, main_runs, where)
    runs += vary_runs
    if env_name == "carracing":
        _check_carracing_keys(runs, where)
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        raise ValueError(f"{where}: two runs share a name; give each extra its own name")
    test = spec.get("test", {})
    allowed_test = {"pairs"} if env_name == "robotnav" else {"per_kind"}
    if not isinstance(test, dict) or set(test) - allowed_test:
        bad = sorted(set(test) - allowed_test) if isinstance(test, dict) else test
        raise ValueError(
            f"{where} [test]: {bad!r} not allowed; the keys are {sorted(allowed_test)}"
            " (per_kind: tracks per colour kind; pairs: robot start/goal pairs)"
        )
    per_kind = test.get("per_kind", [5])
    if isinstance(per_kind, int):
        per_kind = [per_kind]
    _int_list({"per_kind": per_kind}, "per_kind", f"{where} [test]")
    if 0 in per_kind:
        raise ValueError(f"{where} [test]: per_kind={per_kind!r}: tracks per kind must be >= 1")
    pairs = None
    if env_name == "robotnav":
        pairs = _positive_int(test, "pairs", f"{where} [test]", 500)
        per_kind = []
    validation = _table(spec, "validation", where)
    allowed_val = {"every", "select", "pairs" if env_name == "robotnav" else "tracks"}
    if validation.get("select", "return") not in ("return", "success"):
        raise ValueError(
            f"{where} [validation]: select={validation['select']!r} is not allowed: 'return' "
            "(the best mean return) or 'success' (the most goals reached, then the return)"
        )
    if set(validation) - allowed_val:
        raise ValueError(
            f"{where} [validation]: {sorted(set(validation) - allowed_val)} not "
            f"allowed; the keys are {sorted(allowed_val)}"
        )
    for key in ("every", "tracks", "pairs"):
        _positive_int(validation, key, f"{where} [validation]")
    part = spec.get("part", "carracing" if env_name == "carracing" else env_name)
    if not _word(part):
        raise ValueError(f"{where}: part={part!r} must be a word (letters, digits, - and _)")
    campaign = Campaign(
        name=name,
        root=Path(results) / part / name,
        runs=runs,
        validation=validation,
        test_per_kind=per_kind,
        test_pairs=pairs,
        checkpoint_every=_positive_int(spec, "checkpoint_every", where, 10_000),
        spec_path=path,
        factors=factors,
        closed=_parse_closed(spec.get("closed", {}), runs, where),
    )
    baseline = spec.get("baseline")
    if baseline is not None:
        _use_baseline(campaign, baseline, results, where)
    return campaign


def _parse_closed(closed: Any, runs: list[RunSpec], where: str) -> dict[str, str]:
    """``[closed]``: run name -> the reason it ends before its budget (a non-empty string)."""
    if not isinstance(closed, dict):
        raise ValueError(f'{where} [closed]: must be a table of run name = "reason"')
    names = [r.name for r in runs]
    for name, why in closed.items():
        if name not in names:
            raise ValueError(f"{where} [closed]: unknown run {name!r}; the runs: {names}")
        if not (isinstance(why, str) and why.strip()):
            raise ValueError(f"{where} [closed]: {name} needs a reason (a non-empty string)")
    return dict(closed)


# ---------------------------------------------------------------------------- studies
def _label(value: Any) -> str | None:
    """A value's name in a run name, or None if it has none (a list, a table)."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str) and value and set(value) <= LABEL_CHARS:
        return value
    return None


def _parse_vary(
    spec: dict[str, Any], main: list[RunSpec], where: str
) -> tuple[list[Factor], list[RunSpec]]:
    """The ``[[vary]]`` entries: one Factor each and its runs, seed by seed across factors
    (seed 0 of every factor first), each run the baseline's with the factor's keys changed."""
    vary = spec.get("vary", [])
    if not isinstance(vary, list) or not all(isinstance(v, dict) for v in vary):
        raise ValueError(f"{where}: vary must be a list of tables ([[vary]] entries)")
    if vary and not main:
        raise ValueError(f"{where}: [[vary]] needs the main runs (methods, seeds): the baseline")
    factors: list[Factor] = []
    per_setting: list[tuple[Factor, int, set[int]]] = []
    ref = main[0] if main else None
    for i, v in enumerate(vary):
        vwhere = f"{where} vary[{i}]"
        bad = sorted(set(v) - VARY_KEYS)
        if bad:
            raise ValueError(f"{vwhere}: unknown keys {bad}; allowed: {sorted(VARY_KEYS)}")
        fname = v.get("factor")
        if not (isinstance(fname, str) and fname and set(fname) <= LABEL_CHARS - {"-"}):
            raise ValueError(
                f"{vwhere}: factor={fname!r} must be a word (letters, digits, . + and _)"
            )
        if fname in {f.name for f in factors}:
            raise ValueError(f"{vwhere}: factor {fname!r} is listed twice")
        vwhere = f"{where} vary {fname!r}"
        lists: dict[str, Any] = {}
        for table in ("dqn", "env_settings"):
            t = v.get(table, {})
            if not isinstance(t, dict):
                raise ValueError(f"{vwhere}: {table} must be a table of value lists")
            for key, values in t.items():
                if table == "dqn" and key == "seed":
                    raise ValueError(f"{vwhere}: dqn.seed cannot vary; seeds are the spec's")
                lists[f"{'dqn' if table == 'dqn' else 'env'}.{key}"] = values
        if "steps" in v:
            lists["steps"] = v["steps"]
        if not lists:
            raise ValueError(f"{vwhere}: nothing varies; give dqn, env_settings or steps lists")
        for key, values in lists.items():
            if not (isinstance(values, list) and values):
                raise ValueError(
                    f"{vwhere}: {key}={values!r} must be a non-empty list of values, one per run"
                )
        n = len(next(iter(lists.values())))
        if any(len(x) != n for x in lists.values()):
            lens = {k: len(x) for k, x in lists.items()}
            raise ValueError(f"{vwhere}: the value lists differ in length {lens}; one per value")
        if "steps" in lists and not all(isinstance(s, int) and s >= 1 for s in lists["steps"]):
            raise ValueError(f"{vwhere}: steps={lists['steps']!r} must be integers >= 1")
        settings = [{k: x[j] for k, x in lists.items()} for j in range(n)]
        labels = v.get("labels")
        if labels is None:
            auto = [_label(s[k]) for s in settings for k in s] if len(lists) == 1 else [None]
            if None in auto:
                raise ValueError(
                    f"{vwhere}: give labels = [...] ({n} words naming the values): "
                    + ("several keys vary" if len(lists) > 1 else "a value is not a number/word")
                )
            labels = auto
        if not (
            isinstance(labels, list)
            and len(labels) == n
            and all(isinstance(x, str) and x and set(x) <= LABEL_CHARS for x in labels)
        ):
            raise ValueError(
                f"{vwhere}: labels={labels!r} must be {n} words (letters, digits, . + - _)"
            )
        if len(set(labels)) != n:
            raise ValueError(f"{vwhere}: labels={labels!r} repeat a name")
        base = _setting_of(ref, list(lists)) if ref else {}
        base_label = _label(next(iter(base.values()))) if len(base) == 1 else None
        if base_label is None or base_label in labels:
            base_label = "baseline"
        factor = Factor(fname, labels, settings, base_label, base)
        factors.append(factor)
        main_seeds = sorted({r.seed for r in main})
        f_seeds = v.get("seeds", main_seeds)
        if not (
            isinstance(f_seeds, list)
            and f_seeds
            and len(set(f_seeds)) == len(f_seeds)
            and all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in f_seeds)
        ):
            raise ValueError(
                f"{vwhere}: seeds={f_seeds!r} must be a non-empty list of distinct integers "
                f">= 0 (the main runs' seeds are {main_seeds})"
            )
        per_setting += [(factor, j, set(f_seeds)) for j in range(n)]
    runs: list[RunSpec] = []
    seeds = sorted({r.seed for r in main}, key=[r.seed for r in main].index)
    # a factor's seeds beyond the main runs' (more seeds of a value that paid) come after
    # them, each from the main runs' settings with that seed; no baseline run has it
    seeds += sorted({s for _, _, fs in per_setting for s in fs} - set(seeds))
    first = [r for r in main if r.seed == seeds[0]] if seeds else []
    for seed in seeds:
        bases = [r for r in main if r.seed == seed] or [
            replace(r, name=f"{r.method}-{r.mode}-s{seed}", seed=seed, dqn={**r.dqn, "seed": seed})
            for r in first
        ]
        for factor, j, f_seeds in per_setting:
            if seed not in f_seeds:
                continue
            for b in bases:
                runs.append(_varied(b, factor, j, where))
    return factors, runs


def _setting_of(run: RunSpec, keys: list[str]) -> dict[str, Any]:
    """A run's resolved values of ``keys`` ('dqn.gamma', 'env.frame_stack', 'steps')."""
    cfg = preset(run.method, **run.dqn)
    out: dict[str, Any] = {}
    for k in keys:
        if k == "steps":
            out[k] = run.steps
        elif k.startswith("dqn."):
            value = getattr(cfg, k[4:], None)
            out[k] = json.loads(json.dumps(value))  # tuples as lists, as a spec writes them
        else:
            key = k[4:]
            out[k] = run.env[key] if key in run.env else _env_default(run.env["name"], key)
    return out


def _env_default(env_name: str, key: str) -> Any:
    """The default of an env setting the spec leaves out (None where it is not known)."""
    import inspect

    if env_name == "carracing":
        from .carracing import make_carracing as make
    elif env_name == "robotnav":
        from robotnav_env.env import RobotNavEnv as make
    else:
        return None
    p = inspect.signature(make).parameters.get(key)
    return None if p is None or p.default is inspect.Parameter.empty else p.default


def _varied(base: RunSpec, factor: Factor, j: int, where: str) -> RunSpec:
    s = factor.settings[j]
    dqn = {**base.dqn, **{k[4:]: v for k, v in s.items() if k.startswith("dqn.")}}
    env = {**base.env, **{k[4:]: v for k, v in s.items() if k.startswith("env.")}}
    name = f"{factor.name}={factor.labels[j]}-{base.name}"
    try:
        cfg = preset(base.method, **dqn)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where} vary {factor.name!r}, run {name}: {e}") from None
    steps = s.get("steps", base.steps)
    if cfg == preset(base.method, **base.dqn) and env == base.env and steps == base.steps:
        raise ValueError(
            f"{where} vary {factor.name!r}: value {factor.labels[j]!r} ({s}) is the baseline's "
            "own setting; the baseline runs are the spec's main runs, list only other values"
        )
    return RunSpec(name, base.method, base.mode, base.seed, dqn, env, steps, factor.name,
                   factor.name, factor.labels[j])  # fmt: skip


def _check_carracing_keys(runs: list[RunSpec], where: str) -> None:
    import inspect

    from .carracing import make_carracing

    allowed = set(inspect.signature(make_carracing).parameters) - {"render_mode"}
    for r in runs:
        bad = sorted(set(r.env) - allowed - {"name"})
        if bad:
            raise ValueError(
                f"{where}, run {r.name}: unknown env_settings {bad}; "
                f"make_carracing takes {sorted(allowed)}"
            )


def _use_baseline(campaign: Campaign, baseline: Any, results: str | Path, where: str) -> None:
    """Point the main runs at another campaign's dir and check that campaign's frozen spec
    (when it exists) has the same runs with the same settings."""
    if not (isinstance(baseline, str) and baseline.replace("_", "").replace("-", "").isalnum()):
        raise ValueError(f"{where}: baseline={baseline!r} must be a campaign name (a word)")
    if baseline == campaign.name:
        raise ValueError(f"{where}: baseline={baseline!r} is this campaign; leave it out")
    other_root = campaign.root.parent / baseline
    campaign.baseline = baseline
    main = [r for r in campaign.runs if r.group == "main"]
    if not main:
        raise ValueError(f"{where}: baseline={baseline!r} needs the main runs (methods, seeds)")
    by_name = {r.name: r for r in campaign.runs}
    for r in main:
        by_name[r.name] = RunSpec(**{**r.__dict__, "root": other_root})
    campaign.runs = [by_name[r.name] for r in campaign.runs]
    frozen = [p for p in (other_root / "spec.toml", other_root / "spec.json") if p.exists()]
    if not frozen:
        return  # not started yet: each run's config.json is checked when it appears
    other = parse_spec(frozen[0], results=results)
    theirs = {r.name: r for r in other.runs}
    for r in main:
        if r.name not in theirs:
            raise ValueError(
                f"{where}: baseline run {r.name} is not in campaign {baseline!r} "
                f"({frozen[0]}); its runs: {sorted(theirs)}"
            )
        diff = _differences(r, theirs[r.name])
        if diff:
            raise ValueError(
                f"{where}: baseline run {r.name} differs from campaign {baseline!r}'s in "
                f"{diff}; copy its settings exactly"
            )
    for key, mine, their in (
        ("validation", campaign.validation, other.validation),
        ("test.per_kind", campaign.test_per_kind, other.test_per_kind),
        ("test.pairs", campaign.test_pairs, other.test_pairs),
    ):
        if mine != their:
            raise ValueError(
                f"{where}: {key}={mine!r} but baseline campaign {baseline!r} has {their!r}; "
                "the same evaluation, or the numbers do not compare"
            )


def _differences(mine: RunSpec, theirs: RunSpec) -> dict[str, tuple[Any, Any]]:
    """{key: (mine, theirs)} where two runs' resolved settings differ."""
    a, b = preset(mine.method, **mine.dqn).to_dict(), preset(theirs.method, **theirs.dqn).to_dict()
    out = {f"dqn.{k}": (a[k], b.get(k)) for k in a if a[k] != b.get(k)}
    out |= {
        f"env.{k}": (mine.env.get(k), theirs.env.get(k))
        for k in set(mine.env) | set(theirs.env)
        if mine.env.get(k) != theirs.env.get(k)
    }
    if mine.steps != theirs.steps:
        out["steps"] = (mine.steps, theirs.steps)
    return out


def _meta_differences(run: RunSpec, meta: dict[str, Any]) -> dict[str, tuple[Any, Any]]:
    """{key: (spec, config.json)} where a run dir's saved settings differ from the spec's."""
    try:
        saved = DQNConfig.from_dict(meta.get("dqn", {})).to_dict()
    except (TypeError, ValueError):
        return {"dqn": ("?", "unreadable")}
    want = preset(run.method, **run.dqn).to_dict()
    out = {f"dqn.{k}": (want[k], saved.get(k)) for k in want if want[k] != saved.get(k)}
    env = meta.get("env", {})
    out |= {
        f"env.{k}": (run.env.get(k), env.get(k))
        for k in set(run.env) | set(env)
        if run.env.get(k) != env.get(k)
    }
    if meta.get("total_steps") != run.steps:
        out["steps"] = (run.steps, meta.get("total_steps"))
    return out


# ---------------------------------------------------------------------------- state of a run
def eval_file(per_kind: int) -> str:
    """eval.json for the brief's 5 + 5 tracks; eval_<2n>.json for n + n."""
    return "eval.json" if per_kind == 5 else f"eval_{2 * per_kind}.json"


def run_state(campaign: Campaign, run: RunSpec) -> tuple[str, str]:
    """('done' | 'evaluate' | 'running' | 'resume' | 'new' | 'blocked', detail) for one run
    (blocked: closed in the spec with no stopped run to evaluate); a baseline
    run another campaign trains is 'done', 'running', 'elsewhere' (that campaign has it to do)
    or 'mismatch' (its config.json differs from this spec)."""
    if not campaign.trains(run):
        return _baseline_state(campaign, run)
    return _own_state(campaign, run)


def _baseline_state(campaign: Campaign, run: RunSpec) -> tuple[str, str]:
    from .runs import load_json

    d = campaign.run_dir(run)
    state, detail = _own_state(campaign, run)
    if state != "new" and (d / "config.json").exists():
        try:
            diff = _meta_differences(run, load_json(d / "config.json"))
        except (OSError, ValueError):
            diff = {}
        if diff:
            return "mismatch", f"{d} differs from the spec in {diff}"
    where = f"in {campaign.baseline}"
    if state in ("done", "running"):
        return state, f"{detail} ({where})"
    detail = f"{state}: {detail}" if detail else state
    return "elsewhere", f"campaign {campaign.baseline} trains it ({detail})"


def _own_state(campaign: Campaign, run: RunSpec) -> tuple[str, str]:
    from .runs import load_json, run_dir_is_locked

    d = campaign.run_dir(run)
    cfg_path = d / "config.json"
    blocked = f"listed in [closed] ({campaign.closed.get(run.name)}) but "
    if not cfg_path.exists():
        if run.name in campaign.closed:
            return "blocked", blocked + f"{d} holds no run"
        return "new", ""
    if run_dir_is_locked(d):
        last = last_logged(d) or {}
        at = f": {int(last['steps']):,} of {run.steps:,} steps logged" if "steps" in last else ""
        return "running", f"another process holds its lock{at}"
    try:
        meta = load_json(cfg_path)
    except (OSError, ValueError):
        return "resume", "config.json unreadable"
    steps = meta.get("steps_done")
    finished = meta.get("completed") and (steps or 0) >= run.steps
    closed = run.name in campaign.closed and steps is not None
    if finished or closed:
        why = campaign.closed.get(run.name)
        at = f"{steps} steps" if finished else f"closed at {steps:,} of {run.steps:,} steps: {why}"
        missing = [f for f in campaign.eval_files() if not (d / f).exists()]
        if missing:
            return "evaluate", f"{at}; missing {', '.join(missing)}"
        return "done", at
    if run.name in campaign.closed:
        return "blocked", blocked + "its config.json has no steps_done (not stopped cleanly)"
    return "resume", f"stopped at step {steps} ({meta.get('stop_reason', 'killed')})"


def summary(campaign: Campaign, only: list[str] | None = None) -> str:
    """A table of the runs (or those named in ``only``) and their state, a count per state,
    and the frames they have left to train, timed at the rate of all the campaign's done runs."""
    picked = {r.name for r in select_runs(campaign, only)}
    states = {r.name: run_state(campaign, r) for r in campaign.runs}
    runs = [r for r in campaign.runs if r.name in picked]
    rows = [(r.name, *states[r.name]) for r in runs]
    width = max(len(r[0]) for r in rows)
    of = f" of {len(campaign.runs)}" if len(runs) < len(campaign.runs) else ""
    noun = "run" if len(campaign.runs) == 1 else "runs"
    lines = [f"campaign {campaign.name}: {len(rows)}{of} {noun} under {campaign.root}"]
    lines += [f"  {n:<{width}}  {s:<8}  {d}" for n, s, d in rows]
    counts: dict[str, int] = {}
    for _, s, _ in rows:
        counts[s] = counts.get(s, 0) + 1
    lines.append("  " + ", ".join(f"{k}: {v}" for k, v in sorted(counts.items())))
    done = [r for r in campaign.runs if states[r.name][0] == "done"]
    totals = compute_totals(campaign, done)
    if totals["runs"]:
        lines.append(
            f"  done runs: {totals['runs']}, {totals['frames']:,} env frames, "
            f"{totals['wall_s'] / 3600:.2f} h of training (validation included, test "
            f"evaluation not): {totals['frames'] / max(totals['wall_s'], 1e-9):.0f} env frames/s"
        )
    left = frames_left(campaign, [r for r, row in zip(runs, rows, strict=True)
                                  if row[1] in ("new", "resume", "running")])  # fmt: skip
    # The rate of the campaign's own done runs where it has any: a study's reused baseline
    # runs may have been trained by older, slower code.
    own = compute_totals(campaign, [r for r in done if campaign.trains(r)])
    basis, which = (own, "the rate of its own done runs") if own["runs"] else (totals, "that rate")
    if left and basis["wall_s"] > 0:
        rate = basis["frames"] / basis["wall_s"]
        lines.append(
            f"  left to train: {left:,} env frames, ~{left / rate / 3600:.1f} h at {which} "
            "on one worker (test evaluations not included)"
        )
    return "\n".join(lines)


def frames_left(campaign: Campaign, runs: list[RunSpec]) -> int:
    """Env frames still to train for ``runs``: each run's budget (agent steps x its action
    repeat) less what it has done, the larger of config.json's ``frames_done`` (written at a
    stop) and episodes.csv's last 'frames' (a run training now); 0 done for a new run."""
    from .runs import load_json

    left = 0
    for r in runs:
        budget = r.steps * int(r.env.get("action_repeat", 1))
        d, done = campaign.run_dir(r), 0
        try:
            done = int(load_json(d / "config.json").get("frames_done") or 0)
        except (OSError, ValueError):
            pass
        last = last_logged(d) or {}
        done = max(done, int(last.get("frames", 0)))
        left += max(budget - done, 0)
    return left


def last_logged(run_dir: Path) -> dict[str, float] | None:
    """The last row of a run's episodes.csv as numbers (read from the file's end: a long log),
    or None (no row yet, or unreadable)."""
    path = Path(run_dir) / "episodes.csv"
    try:
        with open(path, "rb") as f:
            header = f.readline().decode().strip().split(",")
            f.seek(max(f.seek(0, 2) - 4096, 0))
            lines = f.read().decode(errors="replace").strip().splitlines()
        row = dict(zip(header, lines[-1].split(","), strict=True))
        return {k: float(v) for k, v in row.items()}
    except (OSError, ValueError, IndexError):
        return None


def compute_totals(campaign: Campaign, runs: list[RunSpec]) -> dict[str, Any]:
    """Env frames (config.json 'frames_done') and training wall time (episodes.csv's last
    'wall_time', which carries over resumes) summed over ``runs``."""
    from .runs import load_json

    frames = wall = n = 0
    for r in runs:
        d = campaign.run_dir(r)
        last = last_logged(d)
        try:
            meta = load_json(d / "config.json")
            frames += int(meta.get("frames_done") or last["frames"])
            wall += last["wall_time"]
            n += 1
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return {"runs": n, "frames": frames, "wall_s": wall}


# ---------------------------------------------------------------------------- running
SKIP_STATES = ("done", "running", "elsewhere", "mismatch", "blocked")
"""States the runner leaves alone: finished, locked by another process, another campaign's, or
closed in the spec without a stopped run to evaluate."""


def _validation(campaign: Campaign, run: RunSpec, gamma: float):
    from .evaluate import Validation, validation_seeds

    v = campaign.validation
    if not v:
        return None
    every, tracks = v.get("every", 10_000), v.get("tracks", 5)
    env_cfg = {k: x for k, x in run.env.items() if k != "name"}
    if run.env["name"] == "carracing":
        from .carracing import eval_env_config, make_carracing

        cfg = eval_env_config(env_cfg, randomize=bool(env_cfg.get("randomize", False)))
        return Validation(lambda: make_carracing(**cfg), validation_seeds(tracks), every, gamma,
                          select=v.get("select", "return"))  # fmt: skip
    from .envs import make_env

    if run.env["name"] == "robotnav":  # random start/goal pairs from the validation seeds
        from .robotnav_eval import held_out_env_config

        cfg = held_out_env_config(run.env)
        return Validation(lambda: make_env(cfg), validation_seeds(v.get("pairs", 100)), every,
                          gamma, select=v.get("select", "return"))  # fmt: skip
    return Validation(
        lambda: make_env(run.env),
        validation_seeds(tracks),
        every,
        gamma,
        select=v.get("select", "return"),
    )


def check_envs(campaign: Campaign, runs: list[RunSpec]) -> None:
    """Build each distinct env of ``runs`` once (then close it), so a wrong env setting (a
    RobotNav key, a CarRacing value such as frame_stack = 0 or an unknown action_set) fails
    now, naming the spec and the run, not when its run starts after the others have trained."""
    from .envs import env_spaces

    seen: set[str] = set()
    for run in runs:
        key = json.dumps(run.env, sort_keys=True, default=repr)
        if key in seen:
            continue
        seen.add(key)
        try:
            env_spaces(run.env)
        except (TypeError, ValueError, RuntimeError) as e:
            raise ValueError(f"{campaign.spec_path}, run {run.name}: env settings: {e}") from None


def evaluate_run(campaign: Campaign, run: RunSpec, log=print) -> None:
    """The test evaluations of a trained run (its 'best' policy, chosen by validation)."""
    from .evaluate import eval_seeds, evaluate
    from .runs import load_json, load_policy, save_json

    d = campaign.run_dir(run)
    meta = load_json(d / "config.json")
    chosen = "validation" if campaign.validation else "rolling training mean"
    done = {"completed": bool(meta.get("completed")), "steps_done": meta.get("steps_done"),
            "total_steps": meta.get("total_steps")}  # fmt: skip
    if campaign.test_pairs is not None:  # robotnav: success/collision/timeout, hard cases
        from .robotnav_eval import evaluate_run as evaluate_robot

        if not (d / "eval.json").exists():
            log(f"{run.name}: test evaluation on {campaign.test_pairs} start/goal pairs")
            res = evaluate_robot(d, n=campaign.test_pairs, save=False, device=None)
            save_json(d / "eval.json", res | {"chosen_by": chosen} | done)
        return
    from .envs import env_spaces

    obs_shape, n_actions = env_spaces(run.env)  # a model.pt for another env: a clear error
    policy = load_policy(d, "best", obs_shape=obs_shape, n_actions=n_actions)
    offset = 0
    for n in campaign.test_per_kind:
        out = d / eval_file(n)
        if not out.exists():
            log(f"{run.name}: test evaluation on {n} + {n} tracks -> {out.name}")
            if run.env["name"] == "carracing":
                from .carracing import evaluate_carracing

                cfg = {k: v for k, v in run.env.items() if k != "name"}
                res = evaluate_carracing(policy, cfg, n_per_kind=n, seed_offset=offset)
            else:
                from .envs import make_env

                res = evaluate(policy, lambda: make_env(run.env), eval_seeds(2 * n, offset))
            res |= {"policy": "best", "chosen_by": chosen} | done
            save_json(out, res)
        # The 10-scenario seeds (offset 0) and the larger set's seeds never overlap.
        offset += 2 * n


def train_run(campaign: Campaign, run: RunSpec, progress: bool = False, log=print,
              save_replay: bool = False) -> str:  # fmt: skip
    """Train (or resume) one run to its budget; returns the stop reason. ``save_replay``: the
    replay goes with each checkpoint (see ``train``), so a kill or Ctrl-C resumes exactly."""
    from .envs import make_env
    from .train import train

    if not campaign.trains(run):
        raise ValueError(f"{run.name} is campaign {campaign.baseline}'s run; it trains it")
    d = campaign.run_dir(run)
    cfg = preset(run.method, **run.dqn)
    resume = (d / "config.json").exists()
    for name in campaign.eval_files():  # evaluations of an earlier, shorter budget are stale
        (d / name).unlink(missing_ok=True)
    env = make_env(run.env)
    try:
        res = train(
            env,
            cfg,
            run.steps,
            d,
            resume=resume,
            env_config=run.env,
            checkpoint_every=campaign.checkpoint_every,
            save_replay=save_replay,
            progress=progress,
            validation=_validation(campaign, run, cfg.gamma),
            log=lambda m: log(f"{run.name}: {m}"),
        )
    finally:
        env.close()
    return res.stop_reason


def select_runs(campaign: Campaign, only: list[str] | None = None) -> list[RunSpec]:
    """The campaign's runs, or those named in ``only`` (an unknown name is an error)."""
    runs = campaign.runs
    if only:
        unknown = sorted(set(only) - {r.name for r in runs})
        if unknown:
            raise ValueError(f"unknown runs {unknown}; the campaign has {[r.name for r in runs]}")
        runs = [r for r in runs if r.name in only]
    return runs


def prepare(campaign: Campaign) -> None:
    """Create the campaign's dir and put a frozen copy of the spec beside the runs."""
    campaign.root.mkdir(parents=True, exist_ok=True)
    if campaign.spec_path is not None:
        (campaign.root / f"spec{campaign.spec_path.suffix}").write_text(
            campaign.spec_path.read_text()
        )


def remove_replays(run_dir: Path) -> list[str]:
    """Delete a finished run's replay files (GBs for CarRacing; only a resume needs them)."""
    from .runs import REPLAY_CHUNKS

    gone = []
    for p in sorted(run_dir.glob("replay*.pt")):
        p.unlink()
        gone.append(p.name)
    if (run_dir / REPLAY_CHUNKS).is_dir():
        shutil.rmtree(run_dir / REPLAY_CHUNKS)
        gone.append(REPLAY_CHUNKS)
    return gone


def run_one(campaign: Campaign, run: RunSpec, progress: bool = False, log=print,
            save_replay: bool = False) -> str:  # fmt: skip
    """Bring one run as far as it goes now: 'skipped' (done, or not this process's),
    'done', 'interrupted', or 'stopped' (before its budget; it resumes next time)."""
    state, detail = run_state(campaign, run)
    if state in SKIP_STATES:
        return "skipped"
    if state in ("new", "resume"):
        from .runs import RunLockedError

        log(f"{run.name}: {'start' if state == 'new' else 'resume: ' + detail}")
        try:
            reason = train_run(campaign, run, progress=progress, log=log, save_replay=save_replay)
        except RunLockedError:  # another campaign process took it a moment ago: its run now
            log(f"{run.name}: another process started it first; skipped")
            return "skipped"
        if reason == "interrupted":
            log(f"{run.name}: interrupted; rerun the same command to continue")
            return "interrupted"
        if run_state(campaign, run)[0] != "evaluate":
            log(f"{run.name}: stopped before its budget ({reason}); it will resume")
            return "stopped"
        gone = remove_replays(campaign.run_dir(run))
        if gone:
            log(f"{run.name}: trained; removed {', '.join(gone)}")
    from .runs import RunLockedError, lock_run_dir, unlock_run_dir

    try:  # the test evaluation holds the run's lock too: a second worker skips it
        lock = lock_run_dir(campaign.run_dir(run))
    except RunLockedError:
        log(f"{run.name}: another process is evaluating it; skipped")
        return "skipped"
    try:
        evaluate_run(campaign, run, log=log)
    finally:
        unlock_run_dir(lock)
    log(f"{run.name}: done")
    return "done"


def run_campaign(
    campaign: Campaign,
    *,
    only: list[str] | None = None,
    jobs: int = 1,
    progress: bool = False,
    save_replay: bool = False,
    stock_kernels: bool = False,
    start_until: datetime | None = None,
    log=print,
) -> int:
    """Bring every run of the campaign to 'done'; returns 0, or 1 if a run was interrupted.
    ``save_replay``: checkpoints carry the replay (exact resume after a kill; see ``train``).
    ``start_until``: start (or resume) no training after this time; a run that started before
    it trains on to its budget, and trained runs still get their evaluation."""
    runs = select_runs(campaign, only)
    check_envs(campaign, [r for r in runs if run_state(campaign, r)[0] not in SKIP_STATES])
    prepare(campaign)
    log(summary(campaign))
    if jobs > 1:
        return _run_parallel(campaign, runs, jobs, log, save_replay, stock_kernels, start_until)
    for run in runs:
        if too_late(campaign, run, start_until):
            log(f"{run.name}: not started, it is past --start-until {start_until:%Y-%m-%d %H:%M}")
            continue
        if run_one(campaign, run, progress, log, save_replay) == "interrupted":
            return 1
    log(summary(campaign))
    return 0


def too_late(campaign: Campaign, run: RunSpec, start_until: datetime | None) -> bool:
    """Whether ``run`` would start or resume a training after ``start_until``."""
    if start_until is None or datetime.now() <= start_until:
        return False
    return run_state(campaign, run)[0] in ("new", "resume")


def parse_start_until(text: str, now: datetime | None = None) -> datetime:
    """``HH:MM`` (its next occurrence, local time) or an ISO date and time.

    >>> now = datetime(2026, 12, 18, 23, 50)
    >>> parse_start_until("01:25", now), parse_start_until("23:55", now)
    (datetime.datetime(2026, 12, 19, 1, 25), datetime.datetime(2026, 12, 18, 23, 55))
    >>> parse_start_until("2026-12-19T02:00")
    datetime.datetime(2026, 12, 19, 2, 0)
    """
    now = now or datetime.now()
    try:
        if len(text) <= 5 and ":" in text:
            t = datetime.strptime(text, "%H:%M")
            at = now.replace(hour=t.hour, minute=t.minute, second=0, microsecond=0)
            return at if at > now else at + timedelta(days=1)
        return datetime.fromisoformat(text)
    except ValueError:
        raise ValueError(
            f"--start-until {text!r}: want HH:MM (its next occurrence) or an ISO date and time "
            "such as 2026-12-19T02:00"
        ) from None


def _run_parallel(campaign: Campaign, runs: list[RunSpec], jobs: int, log,
                  save_replay: bool = False, stock_kernels: bool = False,
                  start_until: datetime | None = None) -> int:  # fmt: skip
    """One subprocess per run (``--only NAME``), at most ``jobs`` at a time.

    A Ctrl-C or a kill (SIGTERM, which the CLI turns into KeyboardInterrupt) stops it as it
    stops a sequential campaign: no further run starts, each running child gets one SIGINT (it
    saves its checkpoint, with its replay under ``save_replay``) and is waited for, and the
    return is 1. Each child runs in a session of its own, so a terminal's Ctrl-C reaches it only
    through this one signal: a second one mid-save would cost the checkpoint. A child that ends
    interrupted or failed (nonzero exit) stops new starts too; the others train on to the end.
    """
    import signal
    import threading
    from concurrent.futures import ThreadPoolExecutor

    spec = str(campaign.spec_path)
    todo = [r for r in runs if run_state(campaign, r)[0] not in SKIP_STATES]
    stop = threading.Event()
    lock = threading.Lock()
    running: dict[str, subprocess.Popen] = {}

    def one(run: RunSpec) -> int:
        if stop.is_set():
            return 0
        if too_late(campaign, run, start_until):
            log(f"{run.name}: not started, it is past --start-until {start_until:%Y-%m-%d %H:%M}")
            return 0
        cmd = [sys.executable, "-m", "dqnlib", "campaign", spec, "--only", run.name,
               "--results", str(campaign.root.parents[1])]  # fmt: skip
        cmd += ["--save-replay"] if save_replay else []
        cmd += ["--stock-kernels"] if stock_kernels else []
        with lock:  # no start once stop is set: the interrupt handler sees every child
            if stop.is_set():
                return 0
            running[run.name] = proc = subprocess.Popen(cmd, start_new_session=True)
        try:
            code = proc.wait()
        finally:
            with lock:
                running.pop(run.name, None)
        if code != 0 and not stop.is_set():
            stop.set()
            log(f"{run.name}: exited with code {code}; no further run starts")
        return code

    pool = ThreadPoolExecutor(max_workers=jobs)
    futures = [pool.submit(one, r) for r in todo]
    try:
        codes = [f.result() for f in futures]
    except KeyboardInterrupt:
        stop.set()
        with lock:
            children = list(running.items())
        log("interrupted: no further run starts; "
            + (f"{', '.join(n for n, _ in children)} save their checkpoints"
               if children else "no run was training"))  # fmt: skip
        for _, proc in children:
            proc.send_signal(signal.SIGINT)
        for name, proc in children:
            while True:
                try:
                    proc.wait()
                    break
                except KeyboardInterrupt:  # again: the children are saving; wait on
                    log(f"waiting for {name} to save its checkpoint (kill -9 abandons it)")
        pool.shutdown(wait=True, cancel_futures=True)
        log(summary(campaign))
        return 1
    pool.shutdown()
    log(summary(campaign))
    return int(any(codes))


def check_config(run: RunSpec) -> DQNConfig:
    """The run's DQNConfig (raises a clear error if the spec's values are not allowed)."""
    return preset(run.method, **run.dqn)
