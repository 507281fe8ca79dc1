"""The 900 recipe's section: the recipe as its spec sets it and one table row per lever with
what of it is measured, read from the runs and the specs (the levers campaign's runs against
the recipe's seeds, the RGB-frame recipe against the gray one)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dqnlib.naming import seed_group

from .context import Context
from .goals import CAMPAIGNS, FILES
from .pilot import action_set_pilot_900
from .runs import METHOD_NAMES, Run, budget_txt, discover, inexact_resumes_txt, stopped_brief
from .stats import compare
from .text import code, esc, fmt, load
from .towards900 import recipe_runs

RECIPE = CAMPAIGNS["recipe"]

PLANNED, POOLED = "<planned>", "<pooled>"
"""lever_runs_txt's places of a factor's grouped runs among its texts (compared by identity)."""


def seed_part(name: str) -> str:
    """The end of a run name that names its seed: a run after one of its cell goes by it.

    >>> seed_part("dropout=0.1-double-continuous-s1")
    '-s1'
    """
    return name[len(seed_group(name)[0]) :]


def lever_runs_txt(
    ctx: Context,
    base: list[Run],
    spec: Path | None = None,
    kind: str = "static",
    recipe: str = "the recipe",
) -> dict[str, str]:
    """What a levers campaign (``spec``, by default the levers campaign's) has measured, factor ->
    one text: its runs not started in one entry; its complete tested runs pooled in one
    comparison of their 100 test tracks of ``kind`` against the recipe's completed seeds
    (``base``, named ``recipe``) by compare(), with their inexact resumes named; every other
    run on its own (a stopped run tested as it stopped compared alone, labelled so); {} when
    the spec cannot be read."""
    from dqnlib.campaign import parse_spec

    try:
        c = parse_spec(ctx.spec(CAMPAIGNS["levers"]) if spec is None else spec, results=ctx.results)
    except (OSError, ValueError):
        return {}
    have = {r.path.name: r for r in discover(ctx, "carracing") if r.campaign == c.name}
    gb = [e[kind]["returns"] for r in base for e in [r.evals.get("eval_200.json")] if e]
    where = f"on the 100 {'random-colour' if kind == 'randomized' else 'static'} test tracks"
    parts: dict[str, list[str]] = {}  # factor -> its texts, and where a group's text goes
    planned: dict[str, list[str]] = {}  # factor -> its runs not started: one entry
    pooled: dict[str, list[tuple[str, list, str]]] = {}  # its complete tested runs: one test
    last: dict[str, str] = {}  # factor -> the name of its previous run
    for spec_run in (r for r in c.runs if r.factor):
        f, r = spec_run.factor, have.get(spec_run.name)
        same = seed_group(last.get(f, ""))[0] == seed_group(spec_run.name)[0]
        name = code(seed_part(spec_run.name) if same else spec_run.name)  # then by its seed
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
        return ", ".join(code(n) for n in names[:1] + [seed_part(n) for n in names[1:]])

    def slot_txt(f: str, t: str) -> str:
        if t is PLANNED:
            return names_txt(planned[f]) + " planned, not started"
        if t is not POOLED:
            return t
        runs = pooled[f]
        txt = compare(names_txt([n for n, _, _ in runs]), [g for _, g, _ in runs],
                      recipe, gb, where).rstrip(".")  # fmt: skip
        inexact = [(seed_part(n)[1:], x) for n, _, x in runs if x]
        if inexact:  # by seed where several are pooled
            txt += " (" + "; ".join(x if len(runs) == 1 else f"{s} {x}" for s, x in inexact) + ")"
        return txt

    return {f: f"{code(c.name)}: " + "; ".join(slot_txt(f, t) for t in ts)
            for f, ts in parts.items()}  # fmt: skip


def _mean_of(rows: list[dict], key: str) -> str:
    """The mean of ``key`` over colour_contrast rows (one per run), formatted."""
    return fmt(float(np.mean([r[key] for r in rows])))


def rgb_lever_txt(ctx: Context, car: list[Run]) -> str:
    """The RGB-frame lever (the rgb campaign: the recipe's random-colour runs with
    ``grayscale = false``): its tested runs against the recipe's complete random-colour seeds on
    the 100 random-colour test tracks (a stopped run labelled so), its seeds not started, and
    the split of the returns by the road's gray contrast (experiments/colour_contrast.py's
    file, where it has the runs)."""
    from dqnlib.campaign import parse_spec

    try:
        c = parse_spec(ctx.spec(CAMPAIGNS["rgb"]), results=ctx.results)
    except (OSError, ValueError):
        return "not measured: its spec cannot be read"
    mains = {r.name for r in c.runs if r.group == "main"}  # its levers have their own rows
    have = {r.path.name: r for r in car if r.campaign == c.name and r.path.name in mains}
    base = [r for r in car if r.campaign == RECIPE and r.completed and r.env.get("randomize")]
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
    cc = load(ctx.results / "carracing" / FILES["colour_contrast"])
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


def r900_data(
    ctx: Context, runs: list[Run], goal900: list[str], study: dict[str, list[int]]
) -> dict:
    """The 900 recipe's section: the recipe as its spec sets it, the goal sentences, and one
    table row per lever with what of it is measured (lever_rows)."""
    from dqnlib.campaign import parse_spec

    spec = ctx.spec(RECIPE)
    try:
        c = parse_spec(spec, results=ctx.results)
    except (OSError, ValueError) as e:
        return {"text": [esc(f"{spec.name} could not be read: {e}")], "levers": None}
    main = next(r for r in c.runs if r.group == "main")
    text = [recipe_txt(c, main), *goal900]
    rows = lever_rows(ctx, c, main, [r for r in runs if r.part == "carracing"], study)
    text.append("@tab:levers lists the issue's levers and what of each is measured.")
    return {"text": text, "levers": {"header": ["lever", "in dqnlib", "status"], "rows": rows}}


def recipe_txt(c, main) -> str:
    """The recipe (campaign ``c``, its main run ``main``) as its spec sets it, and how many of
    its runs are done or closed."""
    from dqnlib.campaign import run_state

    dq, env = main.dqn, main.env
    rep = int(env.get("action_repeat", 4))
    own = [r for r in c.runs if c.trains(r)]
    closed = [r.name for r in own if r.name in c.closed and run_state(c, r)[0] == "done"]
    done = sum(run_state(c, r)[0] == "done" for r in own) - len(closed)
    v = c.validation or {}
    return (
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
        + " (@fig:curves, @tab:eval)."
    )


def users_txt(car: list[Run], pred) -> str:
    """The runs whose settings ``pred`` accepts (the first three named), or that none does."""
    names = [r.name for r in car if pred(r)]
    if not names:
        return "not measured: no committed run uses it"
    listed = ", ".join(code(n) for n in names[:3]) + (", ..." if len(names) > 3 else "")
    s = "s" if len(names) > 1 else ""
    return f"used by {len(names)} run{s} ({listed}), not compared"


def factor_txt(study: dict[str, list[int]], *names: str) -> str:
    """How many of the study's runs of the factors ``names`` are done, or that none is one."""
    have = [(f, study[f]) for f in names if f in study]
    if not have:
        return "not a study factor"
    return "factor of the hyperparameter study (discrete baseline): " + "; ".join(
        f"{f} {k} of {n} runs done" for f, (n, k) in have)  # fmt: skip


def _dqn(r: Run, key: str, default):
    return r.dqn.get(key, default)


def lever_rows(ctx: Context, c, main, car: list[Run], study: dict[str, list[int]]) -> list:
    """One row per lever: its name, its setting in dqnlib, and its status read from the runs
    (which use the setting: users_txt; ``study``: factor -> [runs planned, runs done], from
    study_spec_data) and from the levers campaigns (lever_runs_txt)."""
    from gymnasium.envs.box2d.car_racing import FPS

    env = main.env
    base = [r for r in car if r.campaign == c.name and r.completed and not r.env.get("randomize")
            and r.path.name.startswith(f"{main.method}-{main.mode}-")]  # fmt: skip
    levers = lever_runs_txt(ctx, base)
    # the levers tried on the random-colour RGB recipe: against its completed seeds
    rgb = CAMPAIGNS["rgb"]
    rgb_base = [r for r in recipe_runs(ctx, rgb, "double-continuous-s") if r.completed]
    rgb_levers = lever_runs_txt(ctx, rgb_base, ctx.spec(rgb), "randomized", "the RGB recipe")

    def users(pred) -> str:
        return users_txt(car, pred)

    def factor(*names: str) -> str:
        return factor_txt(study, *names)

    def lever(factor_name: str, pred) -> str:
        own = levers.get(factor_name, "")
        used = users(pred)
        if own and used.startswith("not measured"):
            return own
        return used + (f"; {own}" if own else "")

    pilot = action_set_pilot_900(ctx)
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
        ["RGB frames, not gray (ours; random colours)", "`grayscale`", rgb_lever_txt(ctx, car)],
        ["frame stack, action repeat", "`frame_stack`, `action_repeat`",
         factor("frame_stack", "action_repeat")],
        ["network depth/width", "`conv`, `hidden`", factor("network")],
        ["dropout", "`dropout`", lever("dropout", lambda r: (_dqn(r, "dropout", 0) or 0) > 0)],
        ["replay size", "`buffer_size`", factor("buffer_size")],
        ["batch size", "`batch_size`",
         "; ".join(t for t in (factor("batch_size"), levers.get("batch_size", "")) if t)],
        ["target update", "`target_update`, `tau`",
         factor("target_update") + "; Polyak (`tau` < 1): "
         + users(lambda r: (_dqn(r, "tau", 1.0) or 1.0) < 1)],
        ["learning-rate schedule", "`lr_end`, `lr_decay_steps`",
         lever("lr_decay", lambda r: _dqn(r, "lr_end", None) is not None)],
        ["gradient steps per decision", "`gradient_steps`",
         lever("gradient_steps", lambda r: (_dqn(r, "gradient_steps", 1) or 1) > 1)],
        ["n-step returns (an extra)", "`n_step`",
         lever("n_step", lambda r: (_dqn(r, "n_step", 1) or 1) > 1)],
        ["prioritized replay (an extra)", "`per_alpha`, `per_beta`",
         lever("per", lambda r: (_dqn(r, "per_alpha", 0) or 0) > 0)],
    ]  # fmt: skip
    return [[a, b.replace("`", ""), t.replace("`", "")] for a, b, t in rows]  # plain cells
