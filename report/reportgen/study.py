"""The hyperparameter study (its campaign spec's one-factor-at-a-time [[vary]] factors): per
factor value the seeds done, the test mean and the validation AUC, the values whose difference
from the baseline's runs is resolved, and the training length read off the baseline's curves."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .context import Context
from .figures import figure, study_figure
from .goals import CAMPAIGNS
from .runs import METHOD_NAMES
from .stats import compare, difference, estimate
from .text import ci_txt, code, esc, fmt, signed


def study_spec_data(ctx: Context, spec: Path | None = None) -> dict:
    """The study as its spec (``spec``, by default the study campaign's) defines it: per factor
    value the seeds done, the test mean with its two-level bootstrap CI and the area under the
    validation curve; one sentence per value whose difference from the baseline's runs has a CI
    that excludes 0, one for the rest, and one figure (a panel per factor). Baseline runs are
    the spec's main runs (another campaign's, reused). ``counts``: factor -> [runs planned,
    runs done], for the levers table."""
    from dqnlib.analysis import study_runs
    from dqnlib.campaign import parse_spec

    spec = ctx.spec(CAMPAIGNS["study"]) if spec is None else spec
    empty = {"table": None, "figure": None}
    try:
        campaign = parse_spec(spec, results=ctx.results)
    except (OSError, ValueError) as e:
        return {"text": [esc(f"{spec.name} could not be read: {e}")], **empty}
    runs = study_runs(campaign)
    if ctx.committed_only:
        keep = ctx.tracked([r["dir"] / "config.json" for r in runs])
        for r in runs:
            if (r["dir"] / "config.json").resolve() not in keep:
                r["completed"], r["returns"] = False, []
    main = next(r for r in campaign.runs if r.group == "main")
    planned = [r for r in runs if r["factor"] != "baseline"]
    done = [r for r in planned if r["completed"]]
    counts: dict[str, list[int]] = {}
    for r in planned:
        c = counts.setdefault(r["factor"], [0, 0])
        c[0], c[1] = c[0] + 1, c[1] + bool(r["completed"])
    empty["counts"] = counts
    base = [r["returns"] for r in runs if r["factor"] == "baseline" and r["completed"]]
    intro = study_intro(campaign, main, runs, planned, done, base)
    v = campaign.validation or {}
    length = training_length_text(
        [r["dir"] for r in runs if r["factor"] == "baseline" and r["completed"]],
        main.steps, v.get("every", 10_000), v.get("tracks", 5),
    )  # fmt: skip
    if not done:
        return {"text": [intro + " The table, the figure and the effect of each factor appear "
                         "here when its runs are committed.", *([length] if length else [])],
                **empty}  # fmt: skip
    rows, panels, text, fx = study_values(campaign, runs, planned, base)
    text = [intro, *text]
    text += [length] if length else []
    base_means = [float(np.mean(x)) for x in base]
    resolved = sum(v["resolved"] for vals in fx.values() for v in vals.values())
    compared = sum(len(vals) for vals in fx.values())
    return {
        "text": text,
        "fx": fx,
        "base": {
            "mean": fmt(float(np.mean(base_means))),
            "txt": ci_txt(estimate(base)),
            "seeds": len(base),
            "tracks": len(base[0]) if base else 0,
        },
        "n_compared": compared,
        "n_resolved": resolved,
        "chance": f"{compared * 0.05:.1f}",
        "n_factors": len(campaign.factors),
        "steps": f"{main.steps:,}",
        "base_auc": rows[0][-1],
        "frames": {k: f"{main.steps * k:,}" for k in (1, 2, 4, 8)},
        "base_setting": {f.name: f.baseline_label for f in campaign.factors},
        "seeds": sorted({r["seed"] for r in planned}),
        "length": length,
        "counts": counts,
        "table": {
            "header": ["factor", "value", "seeds done", "test mean [95 % CI]", "validation AUC"],
            "rows": rows,
        },
        "figure": figure(
            ctx, study_figure(ctx, panels, base_means), "the study figure was not drawn"
        ),
    }


def study_intro(campaign, main, runs: list[dict], planned: list[dict], done: list[dict],
                base: list) -> str:  # fmt: skip
    """The study's first sentences: what it varies around which recipe, how many of its runs
    are done, and the baseline's seeds."""
    recipe = f"{METHOD_NAMES[main.method]}, {main.mode} mode"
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
    return intro


def study_values(campaign, runs: list[dict], planned: list[dict], base: list):
    """The table's rows (the baseline, then each factor's values), the figure's panels, and the
    sentences on the values against the baseline (effects_txt)."""
    rows = [["(baseline)", "all at the baseline's value", str(len(base)),
             ci_txt(estimate(base)) if base else "–",
             fmt(float(np.nanmean([r["val_auc"] for r in runs
                                   if r["factor"] == "baseline" and r["completed"]])))
             if base else "–"]]  # fmt: skip
    effects, flat, single, panels = [], [], [], []
    fx: dict[str, dict[str, dict]] = {}  # factor -> value -> numbers for the discussion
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
                fx.setdefault(f.name, {})[label] = {
                    "mean": fmt(ma),
                    "diff": signed(ma - mb),
                    "ci": f"[{signed(lo)}, {signed(hi)}]",
                    "lo": lo,
                    "hi": hi,
                    "seeds": len(g),
                    "resolved": bool(lo > 0 or hi < 0),
                    "auc": fmt(float(np.nanmean(aucs))) if aucs else "–",
                }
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
    return rows, panels, effects_txt(effects, flat, single), fx


def effects_txt(effects: list[str], flat: list[str], single: list[str]) -> list[str]:
    """The values whose difference from the baseline excludes 0 (``effects``, one sentence
    each) and how many would by chance, those whose difference does not (``flat``) and those
    with one seed done (``single``), one sentence each."""
    text = list(effects)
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
    return text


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
        f"curves ({n} seed{'s' if n != 1 else ''}, {tracks} validation tracks each time). "
        f"Their mean validation return is {pts} agent "
        f"steps; over the last 40 % of the budget ({marks[2]:,} to {marks[-1]:,} steps) it "
        f"changed by {', '.join(signed(g) for g in gain)} per seed (mean "
        f"{signed(float(np.mean(gain)))}), a reading on few seeds and tracks, not a test."
    )
