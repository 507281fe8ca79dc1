"""Part I's comparisons on equal terms: the best cell, the methods pairwise within a campaign
and control mode (and each method's two modes), the campaign cells' means and IQMs, the bias
of the Q estimates, and random-colour training against its standard-colour twin."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from .runs import (
    METHOD_NAMES,
    Run,
    cell_label,
    colours_of,
    control_of,
    eval_groups,
    is_study,
    rn_planned,
    validation_rows,
)
from .stats import bootstrap_ci, difference, estimate, iqm, n_txt, verdicts
from .text import ci_txt, code, esc, fmt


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
        f"On {tracks}, {among}the highest mean return is that of *{esc(best)}*{label}: "
        f"{ci_txt(est)} (95 % bootstrap CI, {n_txt(scored[best])})."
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
            f"The brief's 10-scenario evaluation is noisy: its 95 % intervals are "
            f"{fmt(min(widths))} to {fmt(max(widths))} points wide "
            f"(up to {max(len(m) for m in cells.values())} seeds per setting), "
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
    by_scope: dict[tuple, dict[str, list[Run]]] = {}
    by_mc: dict[tuple, dict[str, list[Run]]] = {}
    for m in cells.values():
        camp = m[0].campaign
        if not camp:  # a single run outside a campaign has no equal-terms partner
            continue
        scope = (camp, f"{control_of(m[0])}, {colours_of(m[0])}")
        by_scope.setdefault(scope, {})[METHOD_NAMES[m[0].method]] = m
        mc = (camp, f"{METHOD_NAMES[m[0].method]}, {colours_of(m[0])}")
        by_mc.setdefault(mc, {})[control_of(m[0])] = m
    out = []
    order = list(METHOD_NAMES.values())
    by_scope = {k: dict(sorted(v.items(), key=lambda kv: order.index(kv[0])))
              for k, v in by_scope.items()}  # fmt: skip
    for groups in (by_scope, by_mc):
        for (camp, scope), ms in groups.items():
            names = list(ms)
            for i, a in enumerate(names):
                out += [(f"{camp}: {scope}", a, b, ms[a], ms[b]) for b in names[i + 1 :]]
    return out


def pair_stats(cells: dict[str, list[Run]]) -> list[dict]:
    """Each pair of method_pairs on the largest test set both have: its scope, the two names,
    the test set, the groups' sizes, the means and the difference's 95 % bootstrap CI (seeds,
    then tracks): the numbers of @tab:methods, for the table and the verdicts that cite it."""
    out = []
    for scope, a, b, ma, mb in method_pairs(cells):
        pr, ga, gb = common(ma, mb)
        if not pr:
            continue
        xa, xb, lo, hi = difference(a, ga, b, gb, f"in {scope} mode, on {PROTO_TXT[pr]}")
        out.append({"scope": scope, "a": a, "b": b, "proto": pr, "ga": ga, "gb": gb,
                    "xa": xa, "xb": xb, "lo": lo, "hi": hi,
                    "same_method": a not in METHOD_NAMES.values()})  # fmt: skip
    return out


def method_table(cells: dict[str, list[Run]]) -> dict | None:
    """Each pair of method_pairs on the largest test set both have: means, the difference
    with its 95 % bootstrap CI (seeds, then tracks), and the verdict that CI allows."""
    rows = []
    for p in pair_stats(cells):
        scope, a, b, ga, gb = p["scope"], p["a"], p["b"], p["ga"], p["gb"]
        xa, xb, lo, hi = p["xa"], p["xb"], p["lo"], p["hi"]
        verdict = "A higher" if lo > 0 else "A lower" if hi < 0 else "not told apart"
        rows.append([scope, a, b,
                     f"{len(ga[0])} tracks" if p["proto"] == "large" else "10 scenarios",
                     f"{len(ga)} / {len(gb)}", fmt(xa), fmt(xb),
                     f"{fmt(xa - xb)} [{fmt(lo)}, {fmt(hi)}]", verdict])  # fmt: skip
    if not rows:
        return None
    return {"header": ["experiment: context", "A", "B", "test set", "seeds A / B", "mean A",
                       "mean B", "A - B [95 % CI]", "verdict"], "rows": rows}  # fmt: skip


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
    return {"header": ["experiment", "method", "control", "training colours", "seeds finished",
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
    return {"header": ["setting", "seeds", f"Q(s0) - discounted return, last {last} validations "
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
    pairs = [(scope, cell_of_runs[id(ma)], cell_of_runs[id(mb)], a, b)
             for scope, a, b, ma, mb in method_pairs(cells)]  # fmt: skip
    # on equal terms: the runs that used their whole budget (a stopped run's last validations
    # are from earlier in training)
    done = q_gaps({c: [r for r in m if r.completed] for c, m in cells.items()}, last)
    pairs = [p for p in pairs if p[1] in done and p[2] in done]
    sure = []
    for scope, ca, cb, a, b in pairs:
        _, _, lo, hi = difference(ca, done[ca], cb, done[cb], "in Q-estimate bias")
        if lo > 0 or hi < 0:
            where = scope.split(": ", 1)[-1]
            sure.append(esc(f"{a} {'above' if lo > 0 else 'below'} {b} ({where})"))
    if pairs:
        txt += (f". Of the {len(pairs)} equal-terms pairs of @tab:methods (their runs that "
                f"finished their budget), {len(sure)} differ in this bias (95 % CI of the "
                "difference excludes 0)")  # fmt: skip
        txt += (": " + "; ".join(sure)) if sure else ""
    return [txt + "."]


def randomized_pairs(cells: dict[str, list[Run]]) -> list[tuple[str, str, list[str]]]:
    """Each random-colour training cell with its standard-colour twin (same method and
    control; the same campaign where there is one) and why they are not on equal terms
    (budgets, runs stopped early), if they are not."""
    pairs = []
    for c, m in cells.items():
        if not m[0].env.get("randomize"):
            continue
        twins = [c2 for c2, m2 in cells.items() if not m2[0].env.get("randomize")
                 and m2[0].method == m[0].method
                 and control_of(m2[0]) == control_of(m[0])]  # fmt: skip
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
        summary.append(f"Training with random colours against the same setting on standard "
                       f"colours ({n} pair{'s' if n > 1 else ''} on equal terms, larger test "
                       f"set, @tab:random): " + "; ".join(parts) + ".")  # fmt: skip
    table = {"header": ["method, control [experiments: random / standard]", "test set",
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
