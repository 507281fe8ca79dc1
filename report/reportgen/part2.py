"""Part II, robot navigation: its runs pooled per configuration (its seeds), the held-out
success rates with Wilson intervals against the goals of goals.toml, the comparisons on the
same start/goal pairs, and the settings and environment tables, as data.json's ``p2``."""

from __future__ import annotations

import numpy as np

from dqnlib.naming import RunName

from .context import Context
from .goals import RN_GOALS, RN_GROUPS, WINDOW
from .runs import Run, discover, rn_planned, seeds_budget_txt
from .settings import hp_table, show
from .stats import rate_difference, verdicts, wilson
from .text import esc, fmt, load, pct, pct1, signed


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
    """rn_config -> its runs (its seeds)."""
    out: dict[str, list[Run]] = {}
    for r in runs:
        out.setdefault(rn_config(r), []).append(r)
    return out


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
    """The success rate of outcomes with its Wilson 95 % interval."""
    k, n = oc.count("success"), len(oc)
    lo, hi = wilson(k, n)
    return f"{pct1(k / n)} [{pct1(lo)}, {pct1(hi)}]"


def rn_group(run: Run) -> str:
    """A run's role by its campaign (goals.toml's robotnav.groups): main, lever, or its own."""
    return RN_GROUPS.get(run.campaign, run.campaign or "other")


def part2_data(ctx: Context) -> dict:
    """data.json's ``p2``: Part II's tables and sentences."""
    runs = discover(ctx, "robotnav")
    configs = rn_configs(runs)
    d: dict = {"n_runs": len(runs), "n_configs": len(configs)}
    d["runs"] = rn_runs_table(configs)
    d["tests"] = rn_tests_table(configs)
    d["hard"] = rn_hard_table(configs)
    d["text"] = part2_sentences(configs)
    d["compare"] = part2_compare_table(configs)
    d["summary"] = part2_summary(configs) or d["text"][:1]  # the conclusion's (page limit)
    firsts = [m[0] for m in configs.values()]
    d["hp"] = hp_table(firsts, image=False, label=rn_config, budgets=False)
    d["env_settings"], d["env_common"] = rn_env_tables(configs)
    d["changes"] = env_changes(ctx)
    d["env"] = robotnav_env_facts()
    return d


def rn_runs_table(configs: dict[str, list[Run]]) -> dict:
    """One row per configuration: its seeds' training summed or averaged."""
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
    return {
        "header": ["configuration", "scenario", "observation", "seeds", "agent steps of budget",
                   "episodes", "wall min (sum)", f"best {WINDOW}-ep", f"last {WINDOW}-ep"],
        "rows": rows,
    }  # fmt: skip


def rn_tests_table(configs: dict[str, list[Run]]) -> dict:
    """Per configuration and policy (a lever's best only): the held-out outcomes pooled over
    its evaluated seeds, and the default pair's outcome per seed."""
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
    return {
        "header": ["configuration", "policy", "seeds done", "success per seed", "n pairs",
                   "success pooled [Wilson 95 %]", "collision", "timeout", "default pair"],
        "rows": rows,
    }  # fmt: skip


def rn_hard_table(configs: dict[str, list[Run]]) -> dict:
    """Per main configuration: each named hard case's outcome per seed (best policy)."""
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
    return {"header": ["configuration", "named case: outcome per seed (best policy)"],
            "rows": rows}  # fmt: skip


def rn_env_tables(configs: dict[str, list[Run]]) -> tuple[dict, str]:
    """The env settings each configuration has of its own (one row each), and the ones all
    share (one line)."""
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
    table = {
        "header": ["configuration", "scenario", "observation", "its own env settings"],
        "rows": env_rows,
    }
    return table, ", ".join(f"{k}={show(v)}" for k, v in common.items()) or "none"


def env_changes(ctx: Context) -> dict | None:
    """results/robotnav/env_changes.json (the changes made to the environment) as a table."""
    changes = load(ctx.results / "robotnav" / "env_changes.json")
    if not (isinstance(changes, list) and changes):
        return None
    return {
        "header": ["change", "why", "before", "after"],
        "rows": [
            [str(c.get(k, "")) for k in ("change", "why", "before", "after")]
            for c in changes
            if isinstance(c, dict)
        ],
    }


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
    rate, (lo, hi) = oc.count("success") / len(oc), wilson(oc.count("success"), len(oc))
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


def varied_cell(name: str) -> str:
    """The cell a lever run varies: its name ``<factor>=<value>-<method>-<mode>-s<seed>``
    without the factor's value and the seed; '' for a name that is no lever run's.

    >>> varied_cell("map_size=15-double_dueling-obstacles_map-s1")
    'double_dueling-obstacles_map'
    >>> varied_cell("lr=2e-5-double_dueling-obstacles_map-s0")
    'double_dueling-obstacles_map'
    >>> varied_cell("40k-double_dueling-empty_pose-s0"), varied_cell("obstacles_map_creep_65k")
    ('', '')
    """
    try:
        run = RunName.parse(name)
    except ValueError:
        return ""
    return f"{run.method}-{run.mode}" if "=" in run.prefix else ""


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
        if rn_group(m[0]) == "lever":
            tail = varied_cell(m[0].path.name)
        else:  # another campaign's configuration: part2's of the same scenario and observation
            key = (m[0].env.get("scenario"), m[0].env.get("mode"))
            twin = next((c for c, m2 in main.items() if m2[0].campaign == "part2"
                         and (m2[0].env.get("scenario"), m2[0].env.get("mode")) == key),
                        None)  # fmt: skip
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
