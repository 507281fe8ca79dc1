"""Studies: the ``[[vary]]`` factors of a spec, their runs, and how a run's settings compare
with its baseline's (another campaign's run, or a run dir's saved config.json)."""

from __future__ import annotations

import inspect
import json
from dataclasses import replace
from typing import Any

from robotnav_env.env import RobotNavEnv

from ..carracing import make_carracing
from ..checks import is_int
from ..config import DQNConfig, preset
from ..naming import RunName
from .model import Factor, RunSpec

VARY_KEYS = {"factor", "dqn", "env_settings", "steps", "labels", "seeds"}
LABEL_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._+-")
ENV_MAKERS = {"carracing": make_carracing, "robotnav": RobotNavEnv}
"""The constructor whose defaults fill an env setting a spec leaves out, per project env."""


def _label(value: Any) -> str | None:
    """A value's name in a run name, or None if it has none (a list, a table).

    >>> _label(0.95), _label(True), _label("nature"), _label([512])
    ('0.95', 'true', 'nature', None)
    """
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
    for i, v in enumerate(vary):
        factor, f_seeds = _parse_factor(i, v, main, factors, where)
        factors.append(factor)
        per_setting += [(factor, j, f_seeds) for j in range(len(factor.labels))]
    return factors, _vary_runs(main, per_setting, where)


def _parse_factor(
    i: int, v: dict[str, Any], main: list[RunSpec], factors: list[Factor], where: str
) -> tuple[Factor, set[int]]:
    """The ``i``-th ``[[vary]]`` entry as a Factor (``factors``: those before it), and the
    seeds its values run with."""
    vwhere = f"{where} vary[{i}]"
    bad = sorted(set(v) - VARY_KEYS)
    if bad:
        raise ValueError(f"{vwhere}: unknown keys {bad}; allowed: {sorted(VARY_KEYS)}")
    fname = v.get("factor")
    if not (isinstance(fname, str) and fname and set(fname) <= LABEL_CHARS - {"-"}):
        raise ValueError(f"{vwhere}: factor={fname!r} must be a word (letters, digits, . + and _)")
    if fname in {f.name for f in factors}:
        raise ValueError(f"{vwhere}: factor {fname!r} is listed twice")
    vwhere = f"{where} vary {fname!r}"
    lists = _value_lists(v, vwhere)
    n = len(next(iter(lists.values())))
    settings = [{k: x[j] for k, x in lists.items()} for j in range(n)]
    labels = _labels(v.get("labels"), settings, n, vwhere)
    base = _setting_of(main[0], list(lists)) if main else {}
    base_label = _label(next(iter(base.values()))) if len(base) == 1 else None
    if base_label is None or base_label in labels:
        base_label = "baseline"
    main_seeds = sorted({r.seed for r in main})
    f_seeds = v.get("seeds", main_seeds)
    if not (
        isinstance(f_seeds, list)
        and f_seeds
        and len(set(f_seeds)) == len(f_seeds)
        and all(is_int(x) and x >= 0 for x in f_seeds)
    ):
        raise ValueError(
            f"{vwhere}: seeds={f_seeds!r} must be a non-empty list of distinct integers "
            f">= 0 (the main runs' seeds are {main_seeds})"
        )
    return Factor(fname, labels, settings, base_label, base), set(f_seeds)


def _value_lists(v: dict[str, Any], vwhere: str) -> dict[str, list[Any]]:
    """A factor's varied keys ('dqn.gamma', 'env.frame_stack', 'steps'), each with its list of
    values, all of one length."""
    lists: dict[str, Any] = {}
    for table, prefix in (("dqn", "dqn"), ("env_settings", "env")):
        t = v.get(table, {})
        if not isinstance(t, dict):
            raise ValueError(f"{vwhere}: {table} must be a table of value lists")
        for key, values in t.items():
            if table == "dqn" and key == "seed":
                raise ValueError(f"{vwhere}: dqn.seed cannot vary; seeds are the spec's")
            lists[f"{prefix}.{key}"] = values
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
    if "steps" in lists and not all(is_int(s) and s >= 1 for s in lists["steps"]):
        raise ValueError(f"{vwhere}: steps={lists['steps']!r} must be integers >= 1")
    return lists


def _labels(labels: Any, settings: list[dict[str, Any]], n: int, vwhere: str) -> list[str]:
    """The ``n`` values' names in run names: the spec's ``labels``, else each value's own
    (when one key varies and every value has a name)."""
    if labels is None:
        one_key = len(settings[0]) == 1
        auto = [_label(s[k]) for s in settings for k in s] if one_key else [None]
        if None in auto:
            raise ValueError(
                f"{vwhere}: give labels = [...] ({n} words naming the values): "
                + ("a value is not a number/word" if one_key else "several keys vary")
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
    return labels


def _vary_runs(
    main: list[RunSpec], per_setting: list[tuple[Factor, int, set[int]]], where: str
) -> list[RunSpec]:
    """Every factor value's runs, seed by seed: the main runs' seeds first, then a factor's
    seeds beyond them (more seeds of a value that paid), each from the main runs' settings
    with that seed; no baseline run has those."""
    runs: list[RunSpec] = []
    seeds = sorted({r.seed for r in main}, key=[r.seed for r in main].index)
    seeds += sorted({s for _, _, fs in per_setting for s in fs} - set(seeds))
    first = [r for r in main if r.seed == seeds[0]] if seeds else []
    for seed in seeds:
        bases = [r for r in main if r.seed == seed] or [_with_seed(r, seed) for r in first]
        for factor, j, f_seeds in per_setting:
            if seed not in f_seeds:
                continue
            for b in bases:
                runs.append(_varied(b, factor, j, where))
    return runs


def _with_seed(run: RunSpec, seed: int) -> RunSpec:
    """A main run's settings with another seed: the base of a factor's extra seed."""
    name = RunName(run.method, run.mode, seed).format()
    return replace(run, name=name, seed=seed, dqn={**run.dqn, "seed": seed})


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
    make = ENV_MAKERS.get(env_name)
    if make is None:
        return None
    p = inspect.signature(make).parameters.get(key)
    return None if p is None or p.default is inspect.Parameter.empty else p.default


def _varied(base: RunSpec, factor: Factor, j: int, where: str) -> RunSpec:
    """``base`` (a main run) with the settings of ``factor``'s ``j``-th value."""
    s = factor.settings[j]
    dqn = {**base.dqn, **{k[4:]: v for k, v in s.items() if k.startswith("dqn.")}}
    env = {**base.env, **{k[4:]: v for k, v in s.items() if k.startswith("env.")}}
    prefix = f"{factor.name}={factor.labels[j]}"
    name = RunName(base.method, base.mode, base.seed, prefix=prefix).format()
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
