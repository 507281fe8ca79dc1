"""The numbers Part II's prose cites (data.json's ``p2.facts``), each computed from committed
files, and the checks that keep the prose honest: where the data no longer support a sentence
of report/part2.typ, the build stops with a message naming that sentence.

- ``budgets``: the observation comparison among obstacles, with the two budgets; where they
  differ, the validation returns of both at the smaller budget (equal training).
- ``rules``: a hand-written goal seeker (dqnlib.robotnav_eval) on the same held-out pairs as
  the PoseOnly agents, the baseline of notebook 02.
- ``layouts``: results/robotnav/layouts_summary.json (dqnlib.robotnav_worlds), if committed.
- ``targets``: our success targets (goals.toml), named as ours in the text.
"""

from __future__ import annotations

import numpy as np

from .context import Context
from .goals import RN_GOALS
from .runs import Run, validation_rows
from .stats import difference, estimate
from .text import fmt, load, pct, pct1, signed


class ClaimError(ValueError):
    """A sentence of the report that the committed data no longer support."""


def claim(ok: bool, sentence: str, why: str) -> None:
    """Stop the build where ``sentence`` (report/part2.typ's) no longer holds.

    >>> claim(True, "s", "w")
    >>> claim(False, "A beats B", "its CI holds 0")
    Traceback (most recent call last):
    ...
    reportgen.part2_facts.ClaimError: report/part2.typ says "A beats B", but its CI holds 0
    """
    if not ok:
        raise ClaimError(f'report/part2.typ says "{sentence}", but {why}')


def ci1(est: tuple[float, float, float]) -> str:
    """'16.9 % [13.5, 20.5]': a rate and its interval in percent.

    >>> ci1((0.169, 0.135, 0.205))
    '16.9 % [13.5, 20.5]'
    """
    m, lo, hi = est
    return f"{pct1(m)} [{100 * lo:.1f}, {100 * hi:.1f}]"


def diff1(ma: float, mb: float, lo: float, hi: float) -> str:
    """A difference of rates in points with its interval: '−3.9 [−8.9, +1.0]'."""
    return f"{signed(100 * (ma - mb), 1)} [{signed(100 * lo, 1)}, {signed(100 * hi, 1)}]"


def main_config(configs: dict[str, list[Run]], scenario: str, mode: str,
                campaign: str = "part2") -> str | None:  # fmt: skip
    """The configuration of ``campaign`` with that scenario and observation, or None."""
    for cfg, m in configs.items():
        e = m[0].env
        if m[0].campaign == campaign and (e.get("scenario"), e.get("mode")) == (scenario, mode):
            return cfg
    return None


def part2_facts(ctx: Context, configs: dict[str, list[Run]], labels: dict[str, str]) -> dict:
    """data.json's ``p2.facts`` (see the module docstring); checks the prose's claims."""
    return {
        "targets": {s: pct(g) for (s, _), g in RN_GOALS.items()},
        "protocol": protocol_facts(ctx),
        "best_final": best_final_facts(configs, labels),
        "budgets": budget_facts(configs, labels),
        "rules": {s: rule_facts(configs, labels, s) for s in ("obstacles", "empty")},
        "layouts": layouts_facts(ctx),
    }


def protocol_facts(ctx: Context) -> dict | None:
    """The main spec's validation and test protocol (experiments/part2.toml)."""
    from dqnlib.campaign import parse_spec

    try:
        c = parse_spec(ctx.spec("part2"), results=ctx.results)
    except (OSError, ValueError):
        return None
    return {
        "val_every": fmt(c.validation["every"]),
        "val_pairs": str(c.validation["pairs"]),
        "test_pairs": str(c.test_pairs),
        "seeds": str(len({r.seed for r in c.runs})),
    }


def best_final_facts(configs: dict[str, list[Run]], labels: dict[str, str]) -> dict | None:
    """The main obstacle-map configuration's kept ('best') and last ('final') weights on the
    held-out pairs: the text says the kept policy reaches more goals."""
    from .part2 import rn_pooled

    a = main_config(configs, "obstacles", "PoseAndLocalMapInline")
    if not a:
        return None
    pb, pf = rn_pooled(configs[a], "best"), rn_pooled(configs[a], "final")
    if not (pb["groups"] and pf["groups"]):
        return None
    mb, mf, lo, hi = difference("best", pb["groups"], "final", pf["groups"], a)
    claim(mb > mf, "the last weights reach fewer goals than the kept policy",
          f"best {mb:.3f}, final {mf:.3f}")  # fmt: skip
    return {"label": labels[a], "best": ci1(estimate(pb["groups"])),
            "final": ci1(estimate(pf["groups"])),
            "final_per_seed": ", ".join(pct1(x) for x in pf["per_seed"]),
            "diff": diff1(mb, mf, lo, hi)}  # fmt: skip


def budget_facts(configs: dict[str, list[Run]], labels: dict[str, str]) -> dict | None:
    """The local map against PoseOnly among obstacles: both rates, the budgets, and (budgets
    unequal) both validation mean returns at the smaller budget, per seed."""
    from .part2 import rn_estimate, rn_pooled

    a = main_config(configs, "obstacles", "PoseAndLocalMapInline")
    b = main_config(configs, "obstacles", "PoseOnly")
    if not (a and b):
        return None
    pa, pb = rn_pooled(configs[a]), rn_pooled(configs[b])
    if not (pa["groups"] and pb["groups"]):
        return None
    ma, mb, lo, hi = difference(a, pa["groups"], b, pb["groups"], "all seeds")
    claim(lo > 0, "the local map reaches more goals than PoseOnly among obstacles",
          f"the difference's interval is [{lo:.3f}, {hi:.3f}]")  # fmt: skip
    sa, sb = configs[a][0].budget, configs[b][0].budget
    out = {"map": labels[a], "pose": labels[b], "map_rate": ci1(rn_estimate(pa)),
           "pose_rate": ci1(rn_estimate(pb)), "diff": diff1(ma, mb, lo, hi),
           "map_steps": fmt(sa), "pose_steps": fmt(sb), "equal": sa == sb, "val": None}  # fmt: skip
    if sa != sb:
        at = min(sa, sb)
        va = [val_at(r, at) for r in pa["done"]]
        vb = [val_at(r, at) for r in pb["done"]]
        if all(v is not None for v in va + vb):
            claim(min(va) > max(vb), "at the smaller budget every map seed already scores a "
                  "higher validation return than every PoseOnly seed",
                  f"the map's are {va} and PoseOnly's {vb}")  # fmt: skip
            out["val"] = {"steps": fmt(at), "map": ", ".join(fmt(v) for v in va),
                          "pose": ", ".join(fmt(v) for v in vb)}  # fmt: skip
    return out


def val_at(run: Run, steps: int) -> float | None:
    """A run's validation mean return at the last validation within 5 % past ``steps``."""
    rows = [r for r in validation_rows(run) if r["steps"] <= 1.05 * steps]
    return float(rows[-1]["mean"]) if rows else None


def rule_facts(configs: dict[str, list[Run]], labels: dict[str, str], scenario: str):
    """The best hand-written goal seeker (of goal_seeking_policy and rotate_goal_seeking_policy,
    with the agents' own action set) against the PoseOnly agents of ``scenario``: part2's and
    the main configuration with the highest rate, on the very pairs of their test."""
    from dqnlib.robotnav_eval import (
        evaluate_rates,
        goal_seeking_policy,
        rotate_goal_seeking_policy,
    )

    from .part2 import rn_estimate, rn_group, rn_pooled

    cands = {
        c: rn_pooled(m)
        for c, m in configs.items()
        if rn_group(m[0]) == "main"
        and (m[0].env.get("scenario"), m[0].env.get("mode")) == (scenario, "PoseOnly")
    }
    cands = {c: p for c, p in cands.items() if p["groups"]}  # fmt: skip
    if not cands:
        return None
    best = max(cands, key=lambda c: rn_estimate(cands[c])[0])
    r0 = cands[best]["done"][0]
    held = r0.evals["eval.json"]["best"]["held_out"]
    if "starts" not in held:
        return None
    env = {**r0.env, "frame": "world", "mode": "PoseOnly", "random_start_goal": True}
    rules = {
        "turn towards the goal, forward actions only": goal_seeking_policy,
        "turn towards the goal, with the turning actions": rotate_goal_seeking_policy,
    }
    evs = {k: evaluate_rates(f, env, held["seeds"]) for k, f in rules.items()}
    for ev in evs.values():  # the agents' own test pairs, or no comparison
        claim(ev["starts"] == held["starts"] and ev["goals"] == held["goals"],
              "the rule plays the agents' held-out pairs", "the pairs differ")  # fmt: skip
    name = max(evs, key=lambda k: evs[k]["success_rate"])
    x = [[float(o == "success") for o in evs[name]["outcomes"]]]
    ma, mb, lo, hi = difference(best, cands[best]["groups"], "rule", x, scenario)
    verdict = (
        "the learned agent reaches fewer goals"
        if hi < 0
        else "the learned agent reaches more goals"
        if lo > 0
        else "an interval that includes zero"
    )
    claim(lo <= 0, f"the learned PoseOnly agent ({scenario}) is no better than the rule",
          f"the difference's interval is [{lo:.3f}, {hi:.3f}]")  # fmt: skip
    return {"rule": name, "n": len(x[0]), "rule_rate": ci1(estimate(x)), "agent": labels[best],
            "agent_rate": ci1(rn_estimate(cands[best])), "diff": diff1(ma, mb, lo, hi),
            "verdict": verdict, "better": lo > 0,
            "rule_collision": pct1(evs[name]["collision_rate"])}  # fmt: skip


def layouts_facts(ctx: Context) -> dict | None:
    """results/robotnav/layouts_summary.json as rows (per group: the held-out layouts and the
    brief's world with their intervals), its figure, and one generated sentence per group
    trained on one world only; None where the file is not committed."""
    s = load(ctx.results / "robotnav" / "layouts_summary.json")
    if not (isinstance(s, dict) and s.get("groups")):
        return None
    rows, trained_on_one = [], []
    for label, g in s["groups"].items():
        lay, brief = g["layouts"], g["brief"]
        rows.append([label, str(len(g["runs"])), ci1((lay["mean"], *lay["ci"])),
                     ci1((brief["mean"], *brief["ci"])),
                     ", ".join(pct1(v) for v in g["per_seed"]["layouts"])])  # fmt: skip
        if "brief" in label:
            drop = lay["ci"][1] < brief["ci"][0]
            trained_on_one.append(
                f"Trained on the brief's world ({label}), the agents reach the goal on "
                f"{pct1(lay['mean'])} of the pairs on worlds they never saw against "
                f"{pct1(brief['mean'])} on their own world: "
                + ("a real drop (the intervals do not overlap)." if drop else
                   "the intervals overlap.")
            )  # fmt: skip
    first = next(iter(s["groups"].values()))
    fig = "figures/rn_layouts.png"
    return {
        "table": {
            "header": [
                "trained on, budget",
                "seeds",
                "held-out layouts [95 % CI]",
                "brief's world [95 % CI]",
                "layouts per seed",
            ],
            "rows": rows,
        },
        "n_layouts": len(first["test_layouts"]),
        "pairs": first["pairs_per_layout"],
        "brief_pairs": first["brief_pairs"],
        "text": trained_on_one,
        "fig": fig if (ctx.report / fig).is_file() else None,
        "mean": float(np.mean([g["layouts"]["mean"] for g in s["groups"].values()])),
    }


def check_discussion(configs: dict[str, list[Run]], compare: dict | None) -> None:
    """The claims of part2.typ's discussion that rest on the comparison table and the
    outcome rates: longer training paid, the convolution did not, the larger window hurt, our
    obstacle target is met by the longest runs, and failures are collisions more than
    timeouts."""
    from .part2 import rn_pooled

    rows = (compare or {}).get("rows", [])

    def verdict(pred) -> str | None:
        return next((r[-1] for r in rows if pred(r)), None)

    longer = verdict(lambda r: "map, 400k" in r[0] and r[1].endswith("map, 150k"))
    conv = verdict(lambda r: "map_net=conv" in r[0])
    size = verdict(lambda r: "map_size=" in r[0])
    for got, ok, what in (
        (longer, ("A more goals",), "longer training paid for the flat network"),
        (
            conv,
            ("not told apart", "A fewer goals"),
            "the convolutional variant did not pay at 150k steps",
        ),
        (size, ("A fewer goals",), "a larger window is harder to learn"),
    ):
        if got is not None:
            claim(got in ok, what, f"the comparison's verdict is {got!r}")
    for cfg, m in configs.items():
        e = m[0].env
        key = (e.get("scenario"), e.get("mode"))
        if m[0].campaign == "part2_long" and key in RN_GOALS and rn_pooled(m)["groups"]:
            lo = estimate(rn_pooled(m)["groups"])[1]
            claim(key[0] != "obstacles" or lo >= RN_GOALS[key],
                  "the local map lifts success to our target once trained long enough",
                  f"{cfg}'s interval starts at {lo:.3f}")  # fmt: skip
        if m[0].campaign in ("part2", "part2_long") and e.get("mode") == "PoseAndLocalMapInline":
            oc = rn_pooled(m)["outcomes"]
            if oc:
                claim(oc.count("collision") > oc.count("timeout"),
                      "the failures that remain are collisions more often than timeouts",
                      f"{cfg} has {oc.count('collision')} collisions, "
                      f"{oc.count('timeout')} timeouts")  # fmt: skip
