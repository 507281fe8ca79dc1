"""The numbers behind the report's own sentences (the abstract, the verdict on the methods, the
best agents, their failures, the colour contrast), and the checks that keep those sentences
true: report.typ and choice.typ word the claims; each claim's condition is checked here, and a
claim the data no longer support fails the build with ReportCheckError naming it.

>>> tail_p(2, 16) > 0.05, tail_p(6, 16) < 0.05
(True, True)
"""

from __future__ import annotations

import math
import os
import warnings

import numpy as np

from .context import Context
from .figures import figure
from .goals import ADOPTED, CAMPAIGNS, FILES, GOAL900
from .laps import lap_kinds
from .methods import pair_stats, q_gaps
from .runs import METHOD_NAMES, Run, control_of, eval_groups
from .stats import difference, estimate
from .text import ci_txt, fmt, load, signed
from .towards900 import recipe_runs

ALPHA = 0.05
"""Each interval's level is 1 - ALPHA."""


class ReportCheckError(ValueError):
    """A sentence of the report that its data no longer support."""


def check(ok: bool, claim: str, why: str) -> None:
    """Fail the build unless ``ok``: ``claim`` is the sentence (where it is), ``why`` the data.
    With the environment's REPORT_CHECKS=warn (a layout test on stand-in runs) it warns."""
    if ok:
        return
    msg = f"report claim no longer holds: {claim} ({why}); reword it"
    if os.environ.get("REPORT_CHECKS") == "warn":
        warnings.warn(msg, stacklevel=2)
        return
    raise ReportCheckError(msg)


def tail_p(k: int, n: int, p: float = ALPHA) -> float:
    """P(X >= k) for X ~ Binomial(n, p): how likely k or more of n true-null 95 % intervals
    exclude zero by chance."""
    return float(sum(math.comb(n, i) * p**i * (1 - p) ** (n - i) for i in range(k, n + 1)))


def est_d(g: list[list[float]]) -> dict:
    """An estimate as the sentences print it: mean, '[lo, hi]', 'mean [lo, hi]', n."""
    m, lo, hi = estimate(g)
    return {
        "mean": fmt(m),
        "ci": f"[{fmt(lo)}, {fmt(hi)}]",
        "txt": ci_txt((m, lo, hi)),
        "seeds": len(g),
        "tracks": len(g[0]) if g else 0,
        "m": m,
        "lo": lo,
        "hi": hi,
    }


def diff_d(lo: float, hi: float, d: float) -> dict:
    return {
        "d": signed(d),
        "ci": f"[{signed(lo)}, {signed(hi)}]",
        "txt": f"{signed(d)} [{signed(lo)}, {signed(hi)}]",
        "resolved": bool(lo > 0 or hi < 0),
    }


def _cell(cells: dict[str, list[Run]], campaign: str, method: str, mode: str):
    """The standard-colour cell of ``campaign`` with ``method`` in ``mode`` (discrete or
    continuous): (its key, its runs), or (None, [])."""
    for c, m in cells.items():
        r = m[0]
        if (
            r.campaign == campaign
            and r.method == method
            and not r.env.get("randomize")
            and bool(r.env.get("continuous")) == (mode == "continuous")
        ):
            return c, m
    return None, []


def verdict_data(cells: dict[str, list[Run]]) -> dict | None:
    """Which method is best, and why: the method x mode campaign's means per mode, how many of
    its pairwise differences exclude zero against what chance gives, and the Q-estimate bias
    of DQN against Double DQN. Checks each claim report.typ and choice.typ make of them."""
    camp = CAMPAIGNS["methods"]
    stats = [p for p in pair_stats(cells) if p["scope"].startswith(f"{camp}: ")]
    if not stats:
        return None
    sig = [p for p in stats if p["lo"] > 0 or p["hi"] < 0]
    methods = [p for p in stats if not p["same_method"]]
    disc = [p for p in methods if ": discrete" in p["scope"]]
    cont = [p for p in methods if ": continuous" in p["scope"]]
    p_chance = tail_p(len(sig), len(stats))
    claim = "the four methods do not separate at this budget (verdict, abstract, choice.typ)"
    check(
        p_chance >= ALPHA,
        claim,
        f"{len(sig)} of {len(stats)} differences exclude 0, P = {p_chance:.3f} by chance",
    )
    check(
        not any(p["lo"] > 0 or p["hi"] < 0 for p in disc),
        claim,
        "a discrete-mode method difference excludes 0",
    )
    d: dict = {
        "n_pairs": len(stats),
        "n_sig": len(sig),
        "chance": f"{len(stats) * ALPHA:.1f}",
        "p_chance": f"{p_chance:.2f}",
        "n_method_pairs": len(disc),
        "n_cont_sig": sum(p in sig for p in cont),
    }

    def pair_txt(p) -> str:
        where = p["scope"].split(": ", 1)[1].replace(", standard colours", "")
        verb = "above" if p["lo"] > 0 else "below"
        return (
            f"{p['a']} {verb} {p['b']} ({where}, {signed(p['xa'] - p['xb'])} "
            f"[{signed(p['lo'])}, {signed(p['hi'])}])"
        )

    cont_sig = [p for p in cont if p in sig]
    check(
        len(cont_sig) == 1
        and cont_sig[0]["a"] == "DQN"
        and cont_sig[0]["b"] == "Double DQN"
        and cont_sig[0]["hi"] < 0,
        "in continuous mode DQN is below Double DQN, the one resolved method difference "
        "(introduction, verdict)",
        f"continuous differences excluding 0: {len(cont_sig)}",
    )
    dd = METHOD_NAMES["double_dueling"]
    check(
        not any((p["a"] == dd and p["hi"] < 0) or (p["b"] == dd and p["lo"] > 0) for p in methods),
        "Double Dueling DQN was never measurably worse than another method (choice.typ)",
        "a method difference against it excludes 0",
    )
    modes = [p for p in stats if p["same_method"]]
    d["n_mode_pairs"], d["n_mode_sig"] = len(modes), sum(p in sig for p in modes)
    check(
        d["n_mode_sig"] * 2 < len(modes),
        "neither mode is consistently better (verdict)",
        f"{d['n_mode_sig']} of {len(modes)} mode differences resolved",
    )
    hw = [(p["hi"] - p["lo"]) / 2 for p in stats]
    d["hw"] = f"±{fmt(min(hw))} to ±{fmt(max(hw))}"
    d["sig"] = "; ".join(pair_txt(p) for p in sig)
    d["sig_list"] = [pair_txt(p) for p in sig]
    means: dict[str, dict] = {}
    budget = None
    for mode in ("discrete", "continuous"):
        per = {}
        for key, name in METHOD_NAMES.items():
            c, m = _cell(cells, camp, key, mode)
            g = eval_groups(m, "large", "best") if m else []
            if g:
                per[name] = est_d(g)
                budget = budget or m[0].budget
                if mode == "continuous":
                    d["cont_set"] = control_of(m[0]).split("(")[-1].rstrip(")")
        ranked = sorted(per, key=lambda k: -per[k]["m"])
        means[mode] = {"per": per, "ranked": ranked, "best": ranked[0] if ranked else None}
    d["means"] = means
    d["budget"] = f"{budget:,}" if budget else "?"
    disc_rank = means["discrete"]["ranked"]
    check(
        len(disc_rank) >= 2 and all("Dueling" in n for n in disc_rank[:2]),
        "the dueling head gives the two highest discrete-mode means (choice.typ)",
        f"discrete ranking {disc_rank}",
    )
    top = max(
        ((mode, n) for mode in means for n in means[mode]["per"]),
        key=lambda t: means[t[0]]["per"][t[1]]["m"],
    )
    d["top"] = {"mode": top[0], "method": top[1], **means[top[0]]["per"][top[1]]}
    d["q"] = q_verdict(cells, camp)
    d["second"] = means["discrete"]["ranked"][1] if d["top"]["mode"] == "discrete" else None
    return d


def q_verdict(cells: dict[str, list[Run]], camp: str) -> dict:
    """The Q-estimate bias per method and mode (runs that used their whole budget, the last 3
    validations, as @tab:qgap), DQN minus Double DQN in each mode, and the checks on them."""
    done = q_gaps({c: [r for r in m if r.completed] for c, m in cells.items()})
    out: dict = {}
    for mode in ("discrete", "continuous"):
        per = {}
        for key, name in METHOD_NAMES.items():
            c, _ = _cell(cells, camp, key, mode)
            if c in done:
                e = estimate(done[c])
                per[name] = {"txt": ci_txt(e, 1), "m": e[0], "lo": e[1], "hi": e[2]}
        out[mode] = per
        ca, _ = _cell(cells, camp, "dqn", mode)
        cb, _ = _cell(cells, camp, "double", mode)
        if ca in done and cb in done:  # the seed strings of q_gap_sentences: the same interval
            xa, xb, lo, hi = difference(ca, done[ca], cb, done[cb], "in Q-estimate bias")
            out[f"{mode}_dqn_minus_double"] = {
                **diff_d(lo, hi, xa - xb),
                "d1": f"{xa - xb:+.1f}",
                "ci1": f"[{lo:+.1f}, {hi:+.1f}]",
                "by": f"{abs(xa - xb):.1f}",
                "by_ci": f"[{lo:.1f}, {hi:.1f}]",
            }
    c = out.get("continuous_dqn_minus_double")
    check(
        bool(c) and c["resolved"] and c["d"].startswith("+"),
        "the double target lowers the start-state estimate in continuous mode (verdict, "
        "choice.typ)",
        f"DQN - Double DQN bias {c}",
    )
    dq = out.get("continuous", {}).get("DQN")
    check(
        bool(dq) and dq["lo"] < 0 < dq["hi"],
        "DQN's start-state estimate is unbiased in continuous mode (verdict)",
        f"{dq}",
    )
    q = out.get("discrete", {})
    check(
        bool(q) and all(v["hi"] < 0 for v in q.values()),
        "every method underestimates in discrete mode (verdict)",
        f"discrete biases {q}",
    )
    out["disc_range"] = (
        f"{fmt(-max(v['m'] for v in q.values()))} to {fmt(-min(v['m'] for v in q.values()))}"
    )
    return out


def best_agents(ctx: Context, cells: dict[str, list[Run]]) -> dict | None:
    """The two best agents (goals.toml's adopted recipes) on their 100 + 100 test tracks, the
    long training setup they vary, our own targets (GOAL900: ours, not the brief's) and the
    lap analyses of their static test episodes; checks each verdict the text states."""
    recipe = CAMPAIGNS["recipe"]
    out: dict = {
        "target_static": fmt(GOAL900["static"]),
        "target_random": fmt(GOAL900["randomized"]),
    }

    def scores(runs: list[Run], kind: str) -> list[list[float]]:
        return [
            e[kind]["returns"]
            for r in runs
            for e in [r.evals.get("eval_200.json")]
            if e and kind in e
        ]

    long = [r for r in recipe_runs(ctx, recipe, "double-continuous-s") if r.completed]
    long_rnd = [
        r for r in recipe_runs(ctx, recipe, "randomized-double-continuous-s") if r.completed
    ]
    if not long:
        return None
    r0 = long[0]
    out["long"] = {
        "static": est_d(scores(long, "static")),
        "random": est_d(scores(long, "randomized")),
        "steps": f"{r0.budget:,}",
        "frames": f"{r0.budget * int(r0.env.get('action_repeat', 4)):,}",
        "buffer": f"{r0.dqn.get('buffer_size', 0):,}",
        "eps": f"{r0.dqn.get('eps_decay_steps', 0):,}",
        "set": r0.env.get("action_set"),
        "method": METHOD_NAMES[r0.method],
    }
    if long_rnd:
        out["long_rnd"] = {
            "random": est_d(scores(long_rnd, "randomized")),
            "static": est_d(scores(long_rnd, "static")),
        }
    for kind, key in (("static", "tile_skip"), ("randomized", "rgb")):
        a = ADOPTED[kind]
        runs = [r for r in recipe_runs(ctx, a["campaign"], a["prefix"]) if r.completed]
        stopped = [r for r in recipe_runs(ctx, a["campaign"], a["prefix"]) if not r.completed]
        g = scores(runs, kind)
        if not g:
            continue
        other = "randomized" if kind == "static" else "static"
        e = est_d(g)
        base = scores(long if kind == "static" else long_rnd, kind)
        xa, xb, lo, hi = difference(key, g, "long", base, f"{kind} test tracks")
        goal = GOAL900[kind]
        out[key] = {
            **e,
            "per_seed": ", ".join(fmt(float(np.mean(x))) for x in g),
            "other": est_d(scores(runs, other)),
            "lo1": f"{e['lo']:.1f}",
            "vs_long": diff_d(lo, hi, xa - xb),
            "base": est_d(base),
            "met": bool(e["lo"] >= goal),
            "stopped": [f"seed {r.seed} (stopped at {r.steps / r.budget:.0%})" for r in stopped],
        }
    t = out.get("tile_skip")
    check(
        bool(t) and t["met"],
        "the tile-skip agent's interval lies above our 900 target",
        f"{t and t['txt']}",
    )
    check(
        t["vs_long"]["resolved"] and t["vs_long"]["d"].startswith("+"),
        "the tile-skip stop raises the long setup's static score",
        str(t["vs_long"]),
    )
    r = out.get("rgb")
    check(
        bool(r) and r["met"],
        "the RGB agents' interval lies above our 800 target",
        f"{r and r['txt']}",
    )
    check(
        r["vs_long"]["resolved"] and r["vs_long"]["d"].startswith("+"),
        "RGB frames beat grey ones on random-colour tracks",
        str(r["vs_long"]),
    )
    out["laps"] = laps_data(ctx)
    out["ratio"] = fmt(
        r0.budget
        / max(
            1,
            min(r.budget for c in cells.values() for r in c if r.campaign == CAMPAIGNS["methods"]),
        )
    )
    return out


def laps_data(ctx: Context) -> dict:
    """experiments/lap_analysis.py's replays: per file, how the static episodes ended, and how
    many resets left tile 0 visited (the reason a lap that misses a tile never ends)."""
    out = {}
    for key, file in (
        ("long", FILES["lap_analysis"]),
        ("tile_skip", ADOPTED["static"]["lap_analysis"]),
    ):
        data = load(ctx.results / "carracing" / file)
        if not isinstance(data, dict) or not data.get("runs"):
            continue
        eps, kinds = lap_kinds(data)
        out[key] = {"n": len(eps), **{k.replace(" ", "_"): len(v) for k, v in kinds.items()}}
        if key == "long":
            out[key]["tile0"] = sum(0 in e.get("visited_at_reset", []) for e in eps)
    return out


def tail_data(ctx: Context, best: dict | None) -> dict | None:
    """experiments/failure_analysis.py's summaries of the best agents' worst test episodes:
    mean and CVaR-5 % (the mean of the worst 5 %), catastrophic episodes (return below 500)
    and what started and ended them; checks the mean against the test's and the claims the
    text makes of the causes."""
    out = {}
    for key in ("tile_skip", "rgb"):
        f = load(ctx.results / "carracing" / f"failures_{key}.json")
        if not isinstance(f, dict):
            continue
        cat, tail = f["counts"]["catastrophic"], f["counts"]["tail"]
        out[key] = {
            "n": f["test_episodes"],
            "mean": fmt(f["mean"]),
            "cvar": fmt(f["cvar_5pc"]),
            "n_tail": f["worst_5pc_episodes"],
            "n_cat": f["catastrophic_episodes"],
            "below": fmt(f["thresholds"]["catastrophic_below"]),
            "seeds": len(f["per_run"]),
            "cat_trigger": cat["trigger"],
            "cat_outcome": cat["outcome"],
            "tail_trigger": tail["trigger"],
            "tail_outcome": tail["outcome"],
            "low_rgb": f.get("catastrophic_on_the_10pc_lowest_rgb_distance_tracks"),
        }
    if not out:
        return None
    out["figure"] = figure(
        ctx,
        "figures/failures_strips.png",
        "failures_strips.png not drawn: python experiments/failure_analysis.py",
    )
    ts, rgb = out.get("tile_skip"), out.get("rgb")
    if ts and best and best.get("tile_skip"):
        check(
            abs(float(ts["mean"]) - best["tile_skip"]["m"]) < 1,
            "the failure analysis covers the tile-skip agent's test episodes",
            f"its mean {ts['mean']} vs the test's {best['tile_skip']['mean']}",
        )
    if ts:
        t, o = ts["cat_trigger"], ts["tail_outcome"]
        oc = ts["cat_outcome"]
        check(
            t["spin-out"] + t["ran wide"] == ts["n_cat"]
            and oc["stopped"] + oc["drove backwards"] == ts["n_cat"],
            "the static agent's catastrophes begin with over-speed in bends and end frozen "
            "or driving backwards",
            f"triggers {t}, outcomes {o}",
        )
        ts["overspeed_tail"] = t_sum(ts["tail_trigger"], "spin-out", "ran wide")
    if rgb:
        check(
            bool(rgb["low_rgb"]) and rgb["low_rgb"] * 2 > rgb["n_cat"],
            "most RGB catastrophes are on the tracks whose road and grass are closest in RGB",
            f"{rgb['low_rgb']} of {rgb['n_cat']}",
        )
        rgb["drove_off"] = rgb["cat_trigger"]["drove off"]
        check(
            rgb["drove_off"] * 2 > rgb["n_cat"],
            "the RGB agents' catastrophes mostly begin by driving off the road",
            f"{rgb['drove_off']} of {rgb['n_cat']}",
        )
    return out


def t_sum(counts: dict, *keys: str) -> int:
    return int(sum(counts.get(k, 0) for k in keys))


def contrast_data(ctx: Context) -> dict | None:
    """experiments/colour_contrast.py: on the random-colour test tracks, the road's contrast
    against the field in grey levels and in RGB, and the returns of the grey and RGB random-
    colour agents on the low-contrast tracks and the rest; checks that grey frames lose more
    on those tracks than RGB ones."""
    cc = load(ctx.results / "carracing" / FILES["colour_contrast"])
    if not isinstance(cc, dict):
        return None
    runs = cc.get("runs", {})
    gray = [
        v
        for v in runs.values()
        if v["trained_with_random_colours"] and v["frames"] == "gray" and v["completed"]
    ]
    rgb = [v for v in runs.values() if v["trained_with_random_colours"] and v["frames"] == "RGB"]
    if not gray or not rgb:
        return None
    dist = [t["rgb_distance"] for t in cc["per_track"]]
    gl = float(np.mean([v["mean_low_contrast"] for v in gray]))
    gr = float(np.mean([v["mean_rest"] for v in gray]))
    cl = float(np.mean([v["mean_low_contrast"] for v in rgb]))
    cr = float(np.mean([v["mean_rest"] for v in rgb]))
    check(
        gr - gl > cr - cl > -1e9 and gr > gl,
        "grey frames lose more than RGB ones on the low-contrast tracks",
        f"grey {gl:.0f} vs {gr:.0f}, RGB {cl:.0f} vs {cr:.0f}",
    )
    return {
        "n": cc["tracks"],
        "n_low": cc["low_contrast_tracks"],
        "below": fmt(cc["low_contrast_below"]),
        "rgb_median_low": fmt(cc["rgb_distance_of_low_contrast_tracks"]["median"]),
        "rgb_median_all": fmt(float(np.median(dist))),
        "gray_low": fmt(gl),
        "gray_rest": fmt(gr),
        "rgb_low": fmt(cl),
        "rgb_rest": fmt(cr),
        "n_gray": len(gray),
        "n_rgb": len(rgb),
        "rgb_completed": all(v["completed"] for v in rgb),
    }


VARIATION_NAMES = {
    "tile_skip": "tile-skip stop",
    "crop_bar": "cropped indicator bar",
    "dropout": "dropout",
    "batch_size": "batch size",
    "lr_decay": "learning rate decayed to",
    "gradient_steps": "gradient steps per update:",
    "n_step": "n-step returns, n =",
    "per": "prioritized replay, alpha",
}
"""Factor of a variations campaign's run names -> what it changes, in words (its value
follows, unless it is a switch)."""


def variations_table(ctx: Context) -> dict | None:
    """The one-factor variations of the long training setup (the levers campaign, static test
    tracks; the RGB campaign's, random-colour test tracks): per variation its seeds (stopped
    ones labelled), its test mean, its difference from the setup it varies with the 95 %
    bootstrap CI (seeds, then tracks) and the verdict that CI allows. The headline agents'
    rows use the same labels as best_agents, so both quote one interval."""
    from dqnlib.naming import seed_group

    from .runs import discover

    car = discover(ctx, "carracing")
    long = [r for r in recipe_runs(ctx, CAMPAIGNS["recipe"], "double-continuous-s") if r.completed]
    rgb = [r for r in recipe_runs(ctx, CAMPAIGNS["rgb"], "double-continuous-s") if r.completed]
    rows = []
    for camp, base, kind, on in (
        (CAMPAIGNS["levers"], long, "static", "grey, standard colours"),
        (CAMPAIGNS["rgb"], rgb, "randomized", "RGB, random colours"),
    ):
        gb = [e[kind]["returns"] for r in base for e in [r.evals.get("eval_200.json")] if e]
        groups: dict[str, list[Run]] = {}
        for r in car:
            if r.campaign == camp and "=" in r.path.name:
                groups.setdefault(seed_group(r.path.name)[0], []).append(r)
        for prefix, members in sorted(groups.items()):
            tested = [r for r in members if kind in (r.evals.get("eval_200.json") or {})]
            if not tested or not gb:
                continue
            done = [r for r in tested if r.completed] or tested
            g = [r.evals["eval_200.json"][kind]["returns"] for r in done]
            factor = prefix.split("=")[0]
            key = "tile_skip" if (factor == "tile_skip" and camp == CAMPAIGNS["levers"]) else factor
            what = f"{kind} test tracks"
            xa, xb, lo, hi = difference(
                key if camp == CAMPAIGNS["levers"] else f"rgb|{key}", g, "long", gb, what
            )
            stopped = [
                f"s{r.seed} stopped at {r.steps / r.budget:.0%}" for r in done if not r.completed
            ]
            rows.append(
                [
                    on,
                    variation_name(prefix),
                    f"{len(done)}" + (f" ({', '.join(stopped)})" if stopped else ""),
                    fmt(xa),
                    f"{fmt(xb)} ({len(gb)})",
                    f"{signed(xa - xb)} [{signed(lo)}, {signed(hi)}]",
                    "higher" if lo > 0 else "lower" if hi < 0 else "not told apart",
                ]
            )
    if not rows:
        return None
    grey = [r for r in rows if r[0].startswith("grey")]
    higher = [r[1] for r in grey if r[-1] == "higher"]
    lower = [r[1] for r in grey if r[-1] == "lower"]
    check(
        higher == [VARIATION_NAMES["tile_skip"]],
        "none but the tile-skip stop raises the standard-colour score (best agents)",
        f"higher: {higher}",
    )
    return {
        "header": [
            "setup varied",
            "variation",
            "seeds",
            "test mean",
            "setup's mean (seeds)",
            "difference [95 % CI]",
            "verdict",
        ],
        "rows": rows,
        "lower": lower,
        "lower_one_seed": all(r[2].startswith("1") for r in grey if r[-1] == "lower"),
    }


STUDY_RESOLVED = {("frame_stack", "1"), ("lr", "5e-05")}
"""The study's values whose difference from the baseline excludes 0, as report.typ discusses
them (both lower than the baseline)."""


def study_checks(study: dict) -> dict:
    """The claims report.typ makes of the hyperparameter study: which values differ from the
    baseline (STUDY_RESOLVED, both lower), that this many is about what chance gives, and that
    action repeat 2 has the largest drop with an interval that still holds 0."""
    fx = study.get("fx") or {}
    if not fx:
        return {}
    resolved = {(f, v) for f, vals in fx.items() for v, x in vals.items() if x["resolved"]}
    check(
        resolved == STUDY_RESOLVED and all(fx[f][v]["hi"] < 0 for f, v in resolved),
        "only frame_stack = 1 and lr = 5e-05 differ from the baseline, both lower "
        "(hyperparameter section)",
        f"resolved: {sorted(resolved)}",
    )
    n = sum(len(v) for v in fx.values())
    p = tail_p(len(resolved), n)
    check(
        p >= ALPHA,
        "the study's resolved differences are about what chance gives",
        f"{len(resolved)} of {n}, P = {p:.3f}",
    )
    worst = min(
        ((f, v) for f, vals in fx.items() for v in vals),
        key=lambda t: fx[t[0]][t[1]]["lo"] + fx[t[0]][t[1]]["hi"],
    )
    ar = fx.get("action_repeat", {}).get("2")
    check(
        worst == ("action_repeat", "2") and ar is not None and not ar["resolved"],
        "action repeat 2 has the largest drop, unresolved (hyperparameter section)",
        f"largest drop: {worst}",
    )
    hw = sorted((x["hi"] - x["lo"]) / 2 for vals in fx.values() for x in vals.values())
    return {"p_chance": f"{p:.2f}", "hw": f"±{fmt(hw[len(hw) // 2])}"}


def randomized_check(randomized: dict) -> bool:
    """The claim that random-colour training lifts the random-colour score in every pair of
    @tab:random (conclusion, random colours)."""
    rows = (randomized.get("table") or {}).get("rows", [])
    rnd = [r for r in rows if r[2] == "random"]
    check(
        bool(rnd) and all(r[-1] == "random higher" for r in rnd),
        "random-colour training lifts the random-colour score in every pair (section on "
        "random colours, conclusion)",
        f"verdicts {[r[-1] for r in rnd]}",
    )
    return True


def variation_name(prefix: str) -> str:
    """A variation's name in words from its runs' name up to the seed.

    >>> variation_name("per=0.6-double-continuous"), variation_name("tile_skip=true-x")
    ('prioritized replay, alpha 0.6', 'tile-skip stop')
    """
    factor, _, rest = prefix.partition("=")
    value = rest.split("-")[0]
    name = VARIATION_NAMES.get(factor, factor)
    return name if value in ("true", "") else f"{name} {value}"
