"""Reading a campaign spec: every key, value, run and baseline checked before a run trains.

A typo fails at parse time, naming the file, the key and what is allowed; every run's
DQNConfig is built once here, so a bad value never waits hours for its run to start.
"""

from __future__ import annotations

import inspect
import json
from pathlib import Path
from typing import Any

from ..carracing import make_carracing
from ..checks import check_choice, is_int
from ..config import PRESETS, preset
from ..envs import check_env_name
from ..naming import RunName, check_word
from .model import Campaign, RunSpec
from .study import _differences, _parse_vary

try:
    import tomllib
except ImportError:  # Python 3.10
    try:
        import tomli as tomllib
    except ImportError:
        tomllib = None

SPEC_KEYS = {"name", "env", "steps", "methods", "seeds", "dqn", "env_settings", "modes",
             "main_modes", "validation", "test", "extra", "part", "checkpoint_every",
             "description", "baseline", "vary", "closed", "n_envs"}  # fmt: skip
EXTRA_KEYS = {"name", "methods", "modes", "seeds", "dqn", "env_settings", "steps"}
SHARED_TABLES = ("dqn", "env_settings")
"""The tables of settings a spec shares with all its runs and an extra overrides."""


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
    if tomllib is None:
        raise ValueError(f"{path}: reading TOML on Python 3.10 needs `pip install tomli`")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not valid TOML ({e})") from None


def _word(value: Any) -> bool:
    """A name that can be a folder: letters, digits, - and _ (no path separators, no ..)."""
    return isinstance(value, str) and value.replace("_", "").replace("-", "").isalnum()


def _spec_word(value: Any, key: str, where: str) -> str:
    """``value`` of the spec's ``key`` (name, part), which must be a folder name."""
    if not _word(value):
        raise ValueError(f"{where}: {key}={value!r} must be a word (letters, digits, - and _)")
    return value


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
    if not (is_int(v) and v >= 1):
        raise ValueError(f"{where}: {key}={v!r} must be an integer >= 1")
    return v


def _int_list(value: Any, key: str, where: str) -> list[int]:
    """``value`` of ``key``: a non-empty list of integers >= 0 (not bools)."""
    if not (isinstance(value, list) and value and all(is_int(x) and x >= 0 for x in value)):
        raise ValueError(f"{where}: {key}={value!r} must be a non-empty list of integers >= 0")
    return value


def parse_spec(path: str | Path, results: str | Path = "results") -> Campaign:
    """Read and check a spec; every run's DQNConfig and env settings are validated here, so a
    typo fails before hours of training, naming the key and what is allowed."""
    path = Path(path)
    spec = _load(path)
    where = str(path)
    unknown = sorted(set(spec) - SPEC_KEYS)
    if unknown:
        raise ValueError(f"{where}: unknown keys {unknown}; allowed: {sorted(SPEC_KEYS)}")
    name = _spec_word(spec.get("name"), "name", where)
    env_name = spec.get("env", "carracing")
    try:
        check_env_name(env_name)
    except ValueError as e:
        raise ValueError(f"{where}: env: {e}") from None
    steps = spec.get("steps")
    if not (is_int(steps) and steps >= 1):
        raise ValueError(f"{where}: steps={steps!r} must be an integer >= 1 (agent steps)")
    modes = _parse_modes(spec, where)
    shared = {key: _table(spec, key, where) for key in SHARED_TABLES}
    runs: list[RunSpec] = []
    for group in _groups(spec, where):
        runs += _group_runs(spec, group, modes, shared, env_name, steps, where)
    # Seed by seed across the main group and the extras (a stable sort: each group's order
    # within a seed stays), so a campaign cut short has seed 0 of every cell, extras included.
    runs.sort(key=lambda r: r.seed)
    factors, vary_runs = _parse_vary(spec, [r for r in runs if r.group == "main"], where)
    runs += vary_runs
    if env_name == "carracing":
        _check_carracing_keys(runs, where)
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        raise ValueError(f"{where}: two runs share a name; give each extra its own name")
    per_kind, pairs = _parse_test(spec.get("test", {}), env_name, where)
    validation = _parse_validation(spec, env_name, where)
    part = _spec_word(spec.get("part", env_name), "part", where)
    campaign = Campaign(
        name=name,
        root=Path(results) / part / name,
        runs=runs,
        validation=validation,
        test_per_kind=per_kind,
        test_pairs=pairs,
        checkpoint_every=_positive_int(spec, "checkpoint_every", where, 10_000),
        n_envs=_positive_int(spec, "n_envs", where, 1),
        spec_path=path,
        factors=factors,
        closed=_parse_closed(spec.get("closed", {}), runs, where),
    )
    baseline = spec.get("baseline")
    if baseline is not None:
        _use_baseline(campaign, baseline, results, where)
    return campaign


def _parse_modes(spec: dict[str, Any], where: str) -> dict[str, dict[str, Any]]:
    """``[modes.<name>]``: one env variant per mode, each name a part of its runs' names."""
    modes = spec.get("modes", {"default": {}})
    if not (isinstance(modes, dict) and modes and all(isinstance(m, dict) for m in modes.values())):
        raise ValueError(f"{where}: modes must be a table of tables, e.g. [modes.discrete]")
    for mode in modes:
        try:
            check_word("mode", mode)
        except ValueError as e:
            raise ValueError(f"{where}: {e}") from None
    return modes


def _groups(spec: dict[str, Any], where: str) -> list[dict[str, Any]]:
    """The groups of runs: the main one (top-level methods and seeds, every mode or
    ``main_modes``; a spec of extras only has none) and one per ``[[extra]]``."""
    has_main = "methods" in spec or "seeds" in spec or not spec.get("extra")
    main = {"name": None, **{k: spec[k] for k in ("methods", "seeds") if k in spec}}
    if "main_modes" in spec:  # the main runs use only these modes (extras may use the others)
        main["modes"] = spec["main_modes"]
        if not (isinstance(main["modes"], list) and main["modes"]):
            raise ValueError(f"{where}: main_modes={main['modes']!r} must be a non-empty list")
    groups = [main] if has_main else []
    extras = spec.get("extra", [])
    if not isinstance(extras, list):
        raise ValueError(f"{where}: extra must be a list of tables ([[extra]] entries)")
    return groups + [_parse_extra(i, extra, where) for i, extra in enumerate(extras)]


def _parse_extra(i: int, extra: Any, where: str) -> dict[str, Any]:
    """The ``i``-th ``[[extra]]`` group, its tables of settings copied."""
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
    extra = {**extra, **{key: _table(extra, key, ewhere) for key in SHARED_TABLES}}
    if "steps" in extra:
        _positive_int(extra, "steps", ewhere)
    return extra


def _group_runs(
    spec: dict[str, Any],
    g: dict[str, Any],
    modes: dict[str, dict[str, Any]],
    shared: dict[str, dict[str, Any]],
    env_name: str,
    steps: int,
    where: str,
) -> list[RunSpec]:
    """A group's runs, seed by seed, then mode by mode, then method by method."""
    gwhere = where if g["name"] is None else f"{where} extra {g['name']!r}"
    methods = g.get("methods", spec.get("methods"))
    if not (isinstance(methods, list) and methods):
        raise ValueError(f"{gwhere}: methods must be a non-empty list of {list(PRESETS)}")
    for m in methods:
        check_choice("method", m, PRESETS, where=gwhere)
    seeds = _int_list(g.get("seeds", spec.get("seeds")), "seeds", gwhere)
    mode_names = g.get("modes", list(modes))
    for m in mode_names:
        if m not in modes:
            raise ValueError(f"{gwhere}: unknown mode {m!r}; the spec has {list(modes)}")
    runs = []
    for seed in seeds:
        for mode in mode_names:
            for method in methods:
                dqn = {**shared["dqn"], **g.get("dqn", {}), "seed": seed}
                env = {
                    "name": env_name,
                    **shared["env_settings"],
                    **modes[mode],
                    **g.get("env_settings", {}),
                }
                run_name = RunName(method, mode, seed, prefix=g["name"] or "").format()
                try:
                    preset(method, **dqn)
                except (TypeError, ValueError) as e:
                    raise ValueError(f"{gwhere}, run {run_name}: {e}") from None
                runs.append(RunSpec(run_name, method, mode, seed, dqn, env, g.get("steps", steps),
                                    g["name"] or "main"))  # fmt: skip
    return runs


def _parse_test(test: Any, env_name: str, where: str) -> tuple[list[int], int | None]:
    """``[test]``: the tracks per colour kind of each test file, or RobotNav's start/goal
    pairs of its eval.json (then no tracks)."""
    allowed = {"pairs"} if env_name == "robotnav" else {"per_kind"}
    if not isinstance(test, dict) or set(test) - allowed:
        bad = sorted(set(test) - allowed) if isinstance(test, dict) else test
        raise ValueError(
            f"{where} [test]: {bad!r} not allowed; the keys are {sorted(allowed)}"
            " (per_kind: tracks per colour kind; pairs: robot start/goal pairs)"
        )
    per_kind = test.get("per_kind", [5])
    if is_int(per_kind):
        per_kind = [per_kind]
    _int_list(per_kind, "per_kind", f"{where} [test]")
    if 0 in per_kind:
        raise ValueError(f"{where} [test]: per_kind={per_kind!r}: tracks per kind must be >= 1")
    if env_name == "robotnav":
        return [], _positive_int(test, "pairs", f"{where} [test]", 500)
    return per_kind, None


def _parse_validation(spec: dict[str, Any], env_name: str, where: str) -> dict[str, Any]:
    """``[validation]``: how often, on how many tracks (or pairs), and how the best policy is
    chosen."""
    validation = _table(spec, "validation", where)
    allowed = {"every", "select", "pairs" if env_name == "robotnav" else "tracks"}
    if validation.get("select", "return") not in ("return", "success"):
        raise ValueError(
            f"{where} [validation]: select={validation['select']!r} is not allowed: 'return' "
            "(the best mean return) or 'success' (the most goals reached, then the return)"
        )
    if set(validation) - allowed:
        raise ValueError(
            f"{where} [validation]: {sorted(set(validation) - allowed)} not "
            f"allowed; the keys are {sorted(allowed)}"
        )
    for key in ("every", "tracks", "pairs"):
        _positive_int(validation, key, f"{where} [validation]")
    return validation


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


def _check_carracing_keys(runs: list[RunSpec], where: str) -> None:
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
    if not _word(baseline):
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
