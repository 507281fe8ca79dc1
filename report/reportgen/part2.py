"""Part II, robot navigation: its runs pooled per configuration (its seeds), the held-out
success rates with the two-level bootstrap of Part I (seeds, then start/goal pairs) against
our targets of goals.toml, the comparisons on the same start/goal pairs, and the settings and
environment tables, as data.json's ``p2`` (part2_facts adds the numbers the prose cites)."""

from __future__ import annotations

import re

import numpy as np

from dqnlib.naming import RunName

from .context import Context
from .goals import RN_GOALS, RN_GROUPS, WINDOW
from .runs import Run, discover, rn_planned, seeds_budget_txt
from .settings import hp_table, show
from .stats import difference, estimate
from .text import esc, fmt, load, pct, pct1, signed

SCENARIO_WORDS = {"empty": "borders only", "obstacles": "obstacles", "random": "generated worlds"}
"""How a scenario is named in the report's labels."""
OBS_WORDS = {"PoseOnly": "pose", "PoseAndLocalMapInline": "pose + map"}
"""How an observation mode is named in the report's labels."""
QUALIFIERS = {"part2_select": "best by validation success"}
"""What a group of runs (its folder) changes beyond what its label already says."""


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


def rn_label(members: list[Run]) -> str:
    """A configuration as the report names it: scenario, observation, budget, and what else
    it changes (its varied factor, or its group's qualifier).

    >>> class R:
    ...     env = {"scenario": "obstacles", "mode": "PoseAndLocalMapInline"}
    ...     budget, campaign = 150_000, "part2_levers"
    ...     class path: name = "lr=0.0002-double_dueling-obstacles_map-s0"
    >>> rn_label([R()])
    'obstacles, pose + map, 150k, lr=0.0002'
    """
    r = members[0]
    if r.campaign == "ablation":
        return f"ablation run {r.path.name}"
    scen = str(r.env.get("scenario"))
    parts = [SCENARIO_WORDS.get(scen, scen), OBS_WORDS.get(str(r.env.get("mode")), "?"),
             f"{round(r.budget / 1000)}k"]  # fmt: skip
    factor = varied_factor(r.path.name)
    if factor:
        parts.append(factor)
    elif (r.campaign or "") in QUALIFIERS:
        parts.append(QUALIFIERS[r.campaign])
    return ", ".join(parts)


def rn_labels(configs: dict[str, list[Run]]) -> dict[str, str]:
    """configuration -> its label (rn_label), made unique by the configuration's name where
    two would read the same."""
    labels = {c: rn_label(m) for c, m in configs.items()}
    counts: dict[str, int] = {}
    for v in labels.values():
        counts[v] = counts.get(v, 0) + 1
    return {c: (v if counts[v] == 1 else f"{v} ({c})") for c, v in labels.items()}


def rn_pooled(members: list[Run], pol: str = "best", part: str = "held_out") -> dict:
    """Outcomes of a configuration's evaluated runs, pooled (``outcomes``) and per seed
    (``groups``: 1.0 for each success); the others listed. A campaign's run (its dir has the
    frozen spec.toml beside it) counts only once it is complete, since it may still be
    training; an ablation run that stopped early counts and is marked (``stopped``)."""
    done, left, per_seed, oc, groups = [], [], [], [], []
    for r in members:
        t = (rn_tests(r.evals.get("eval.json") or {}).get(pol) or {}).get(part)
        managed = (r.path.parent / "spec.toml").exists() or (r.path.parent / "spec.json").exists()
        if t and (r.completed or not managed):
            done.append(r)
            per_seed.append(t["outcomes"].count("success") / len(t["outcomes"]))
            oc += t["outcomes"]
            groups.append([float(o == "success") for o in t["outcomes"]])
        else:
            left.append(r)
    stopped = [r for r in done if not r.completed]
    return {"done": done, "left": left, "per_seed": per_seed, "outcomes": oc,
            "groups": groups, "stopped": stopped}  # fmt: skip


def rn_estimate(p: dict) -> tuple[float, float, float]:
    """A pooled configuration's success rate: the mean over seeds of each seed's rate, with
    the 95 % bootstrap interval over seeds, then start/goal pairs (one seed: pairs only)."""
    return estimate(p["groups"])


def rn_rate_txt(p: dict) -> str:
    """'93.5 % [90.9, 95.7]': rn_estimate in percent."""
    m, lo, hi = rn_estimate(p)
    return f"{pct1(m)} [{100 * lo:.1f}, {100 * hi:.1f}]"


def rn_group(run: Run) -> str:
    """A run's role by its campaign (goals.toml's robotnav.groups): main, lever, or its own."""
    return RN_GROUPS.get(run.campaign, run.campaign or "other")


def part2_data(ctx: Context) -> dict:
    """data.json's ``p2``: Part II's tables, sentences and the numbers its prose cites."""
    from .part2_facts import check_discussion, part2_facts

    runs = discover(ctx, "robotnav")
    configs = rn_configs(runs)
    labels = rn_labels(configs)
    d: dict = {"n_runs": len(runs), "n_configs": len(configs)}
    # the single-seed ablation runs are the measurements of the changes table, not configs
    shown = {c: m for c, m in configs.items() if rn_group(m[0]) != "ablation"}
    d["ablation"] = [m[0].path.name for c, m in configs.items() if c not in shown]
    d["env_settings"], d["env_common"] = rn_env_tables(shown, labels)
    d["runs"] = rn_runs_table(shown, labels, d["env_settings"])
    d["tests"] = rn_tests_table(shown, labels)
    d["hard"] = rn_hard_table(configs, labels)
    d["text"] = part2_sentences(configs, labels)
    d["compare"] = part2_compare_table(configs, labels)
    d["variants"] = variants_sentence(d["compare"])
    check_discussion(configs, d["compare"])
    d["summary"] = part2_summary(configs, labels) or d["text"][:1]  # the conclusion's
    by_run = {m[0].name: labels[c] for c, m in configs.items()}
    firsts = [m[0] for m in shown.values()]
    d["hp"] = hp_table(firsts, image=False, label=lambda r: by_run.get(r.name, r.name),
                       budgets=False)  # fmt: skip
    d["changes"] = env_changes(ctx)
    d["env"] = robotnav_env_facts()
    d["facts"] = part2_facts(ctx, configs, labels)
    return d


def rn_runs_table(configs: dict[str, list[Run]], labels: dict[str, str], env: dict) -> dict:
    """One row per configuration: its own env settings (``env``: rn_env_tables'), and its
    seeds' training summed or averaged."""
    rows = []
    own = dict(env["rows"])
    for cfg, members in configs.items():
        rows.append(
            [
                labels[cfg],
                own.get(labels[cfg], "–"),
                ", ".join(str(r.seed) for r in members),
                seeds_budget_txt(members),
                str(sum(len(r.episodes) for r in members)),
                f"{sum(r.wall_s() for r in members) / 60:.0f}",
                fmt(float(np.mean([r.best20() for r in members]))),
                fmt(float(np.mean([r.last20() for r in members]))),
            ]
        )
    return {
        "header": ["configuration", "env settings", "seeds", "agent steps of budget", "episodes",
                   "wall min (sum)", f"best {WINDOW}-ep", f"last {WINDOW}-ep"],
        "rows": rows,
    }  # fmt: skip


def rn_tests_table(configs: dict[str, list[Run]], labels: dict[str, str]) -> dict:
    """Per configuration and policy (the final policy for the main ones only): the held-out
    success (seed mean with its two-level bootstrap interval), per seed, and the default
    pair's outcome per seed."""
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
                    labels[cfg],
                    pol,
                    f"{len(p['done'])} of {rn_planned(members)}"
                    + (f" ({len(p['stopped'])} stopped early)" if p["stopped"] else ""),
                    ", ".join(pct1(x) for x in p["per_seed"]),
                    str(n),
                    rn_rate_txt(p),
                    pct1(oc.count("collision") / n),
                    pct1(oc.count("timeout") / n),
                    " ".join(t["outcomes"][0][0].upper() for t in dflt if t) or "–",
                ]
            )
    return {
        "header": ["configuration", "policy", "seeds", "success per seed", "pairs",
                   "success [95 % CI]", "collision", "timeout", "default pair"],
        "rows": rows,
    }  # fmt: skip


def rn_hard_table(configs: dict[str, list[Run]], labels: dict[str, str]) -> dict:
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
            rows.append([labels[cfg], "; ".join(f"{n.replace('_', ' ')}: {''.join(o)}"
                                                for n, o in cases.items())])  # fmt: skip
    return {"header": ["configuration", "named case: outcome per seed (best policy)"],
            "rows": rows}  # fmt: skip


def rn_env_tables(configs: dict[str, list[Run]], labels: dict[str, str]) -> tuple[dict, str]:
    """The env settings each configuration has of its own (one row each), and the ones all
    share (one line)."""
    env_rows = []
    extras = [
        {k: v for k, v in m[0].env.items() if k not in ("name", "scenario", "mode")}
        for m in configs.values()
    ]
    common = {k: v for k, v in (extras[0] if extras else {}).items()
              if all(e.get(k, object()) == v for e in extras)}  # fmt: skip
    for cfg, extra in zip(configs, extras, strict=True):
        own = {k: v for k, v in extra.items() if k not in common}
        env_rows.append([labels[cfg], ", ".join(f"{k}={show(v)}" for k, v in own.items()) or "–"])
    table = {"header": ["configuration", "its own env settings"], "rows": env_rows}
    return table, ", ".join(f"{k}={show(v)}" for k, v in common.items()) or "none"


CHANGE_WORDING = (
    (re.compile(r" on the campaign runner"), ""),
    (re.compile(r"\(part2_levers, same seeds\)"), "(same seeds)"),
    (re.compile(r" \(git [0-9a-f]{7,40}\)"), ""),
    (re.compile(r",? back to back at [0-9:]+ UTC \(load average [^)]*\)"), ", back to back"),
)
"""The build's notes in env_changes.json that a reader does not need: where a run came from
and the machine's state during a timing (the JSON keeps them)."""


def change_text(text: str) -> str:
    """An env_changes.json cell as the table prints it (CHANGE_WORDING applied).

    >>> change_text("the old (git b96e9a3) and the new env, back to back at 09:29 UTC "
    ...             "(load average about 2.5 from other jobs), copied")
    'the old and the new env, back to back, copied'
    """
    for pat, repl in CHANGE_WORDING:
        text = pat.sub(repl, text)
    return text


def env_changes(ctx: Context) -> dict | None:
    """results/robotnav/env_changes.json (the changes made to the environment) as a table."""
    changes = load(ctx.results / "robotnav" / "env_changes.json")
    if not (isinstance(changes, list) and changes):
        return None
    return {
        "header": ["change", "why", "before", "after"],
        "rows": [
            [change_text(str(c.get(k, ""))) for k in ("change", "why", "before", "after")]
            for c in changes
            if isinstance(c, dict)
        ],
    }


def rn_goal_sentence(cfg: str, members: list[Run], p: dict, brief: bool = False,
                     label: str | None = None) -> str:  # fmt: skip
    """One configuration's held-out success with its interval, checked against our target;
    ``brief`` (the conclusion): without the per-seed rates and the collision rate."""
    r0 = members[0]
    key = (str(r0.env.get("scenario")), str(r0.env.get("mode")))
    name = label or cfg
    n_all, n_done = rn_planned(members), len(p["done"])
    if not p["outcomes"]:
        return esc(f"{name}: no finished, evaluated run yet ({n_all} planned).")
    oc = p["outcomes"]
    rate, lo, hi = rn_estimate(p)
    ci = f"95 % CI {pct1(lo)} to {pct1(hi)}"
    if brief:
        txt = f"{name} ({n_done} of {n_all} seeds): {pct1(rate)} of {len(oc)} held-out pairs ({ci})"
    else:
        txt = (
            f"{name} ({n_done} of {n_all} seeds finished): best policies reach the goal on "
            f"{pct1(rate)} of {len(oc)} held-out pairs ({ci}; per seed "
            f"{', '.join(pct1(x) for x in p['per_seed'])}), "
            f"{pct1(oc.count('collision') / len(oc))} collisions"
        )
    goal = RN_GOALS.get(key)
    if goal is not None:
        if lo >= goal:
            verdict = f"our target of {pct(goal)} is met" + ("" if brief else ", with the whole "
                                                             "interval above it")  # fmt: skip
        elif rate >= goal:
            verdict = f"our target of {pct(goal)} is met by the mean, not by the interval"
        else:
            verdict = f"our target of {pct(goal)} is not met"
        if lo < goal and pct1(lo) == pct1(goal):
            verdict += f" (its low end is {100 * lo:.2f} %)"
        if n_done < 3:
            verdict += f" (only {n_done} seed(s); the target asks for 3)"
        txt += f"; {verdict}"
    return esc(txt + ".")


def varied_factor(name: str) -> str:
    """The factor a one-factor variant run changes (``<factor>=<value>-<method>-<mode>-s<n>``),
    '' for any other run.

    >>> varied_factor("map_size=15-double_dueling-obstacles_map-s1")
    'map_size=15'
    >>> varied_factor("40k-double_dueling-empty_pose-s0"), varied_factor("obstacles_map_65k")
    ('', '')
    """
    try:
        run = RunName.parse(name)
    except ValueError:
        return ""
    return run.prefix if "=" in run.prefix else ""


def varied_cell(name: str) -> str:
    """The configuration a one-factor variant run varies: its name without the factor's
    value and the seed; '' for a name that is no such run's.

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


def part2_pairs(configs: dict[str, list[Run]]) -> list[tuple[str, dict, str, dict, str]]:
    """The comparisons of Part II: the local map against PoseOnly among obstacles (all
    seeds); every other main configuration and every one-factor variant against part2's runs
    of the same seeds. (a, a's pooled outcomes, b, b's, on what)."""
    main = {c: m for c, m in configs.items() if rn_group(m[0]) == "main"}
    pooled = {c: rn_pooled(m) for c, m in main.items()}
    out = []
    by_key: dict = {}
    for cfg, m in main.items():
        by_key.setdefault((str(m[0].env.get("scenario")), str(m[0].env.get("mode"))), cfg)
    a, b = by_key.get(("obstacles", "PoseAndLocalMapInline")), by_key.get(("obstacles", "PoseOnly"))
    if a and b and pooled[a]["outcomes"] and pooled[b]["outcomes"]:
        out.append((a, pooled[a], b, pooled[b], "all seeds"))
    others = [c for c, m in main.items() if m[0].campaign != "part2"]
    others += [c for c, m in configs.items() if rn_group(m[0]) == "lever"]
    for cfg in others:
        m = configs[cfg]
        if rn_group(m[0]) == "lever":
            tail = varied_cell(m[0].path.name)
        else:  # another group's configuration: part2's of the same scenario and observation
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
            out.append((cfg, p, base_cfg, base, f"same seeds ({len(seeds)})"))
    return out


def rate_diff(a: str, pa: dict, b: str, pb: dict, what: str):
    """(rate a, rate b, 95 % CI low, high of a - b): stats.difference on the per-seed 0/1
    outcomes, seeds then pairs resampled on each side, as Part I's differences of returns."""
    return difference(a, pa["groups"], b, pb["groups"], what)


def part2_compare_table(configs: dict[str, list[Run]], labels: dict[str, str]) -> dict | None:
    """part2_pairs as rows: both success rates, the difference with its 95 % bootstrap CI
    (seeds, then pairs), and the verdict that CI allows."""
    rows = []
    for a, pa, b, pb, what in part2_pairs(configs):
        ra, rb, lo, hi = rate_diff(a, pa, b, pb, what)
        verdict = "A more goals" if lo > 0 else "A fewer goals" if hi < 0 else "not told apart"
        rows.append([labels[a], labels[b], what, pct1(ra), pct1(rb),
                     f"{signed(100 * (ra - rb), 1)} [{signed(100 * lo, 1)}, "
                     f"{signed(100 * hi, 1)}]",
                     verdict])  # fmt: skip
    if not rows:
        return None
    return {"header": ["A", "B", "seeds", "success A", "success B",
                       "A - B, points [95 % CI]", "verdict"], "rows": rows}  # fmt: skip


def variants_sentence(table: dict | None) -> str | None:
    r"""What the one-factor variants of @tab:rn-compare show: those whose interval excludes
    zero, with their differences, then how many cannot be told apart from the runs they vary.

    >>> t = {"rows": [["m, lr=1", "m", "s", "", "", "-0.7 [-3.9, +2.5]", "not told apart"],
    ...               ["m, size=15", "m", "s", "", "", "-7.7 [-14.6, -0.8]", "A fewer goals"]]}
    >>> s = variants_sentence(t)
    >>> s.startswith("Of the 2 one-factor variants, size=15 (−7.7 \\[−14.6, −0.8\\] points)")
    True
    >>> s.endswith("it varies, on the same seeds; the other 1 cannot be told apart from them.")
    True
    """
    rows = [r for r in (table or {}).get("rows", []) if r[0].startswith(r[1] + ", ")]
    if not rows:
        return None
    parts = []
    for verdict, word in (("A fewer goals", "fewer"), ("A more goals", "more")):
        these = [f"{r[0][len(r[1]) + 2:]} ({r[5].replace('-', '−')} points)"
                 for r in rows if r[-1] == verdict]  # fmt: skip
        if these:
            one = len(these) == 1
            parts.append(f"{' and '.join(these)} reach{'es' if one else ''} {word} goals than "
                         f"the runs {'it varies' if one else 'they vary'}")  # fmt: skip
    rest = sum(r[-1] == "not told apart" for r in rows)
    txt = f"Of the {len(rows)} one-factor variants, "
    if parts:
        txt += "; ".join(parts) + ", on the same seeds"
        txt += f"; the other {rest} cannot be told apart from them." if rest else "."
    else:
        txt += f"none can be told apart from the runs they vary (all {rest} intervals hold 0)."
    return esc(txt)


def part2_sentences(configs: dict[str, list[Run]], labels: dict[str, str]) -> list[str]:
    """The main configurations that the conclusion does not name, against our targets."""
    main = {c: m for c, m in configs.items() if rn_group(m[0]) == "main"}
    if not main:
        return ["No Part II run (experiments/part2.toml) is committed yet."]
    shown = {best for best, _ in part2_goal_configs(main)}
    others = [rn_goal_sentence(cfg, m, rn_pooled(m), brief=True, label=labels[cfg])
              for cfg, m in main.items() if cfg not in shown]  # fmt: skip
    return [" ".join(others)] if others else []


def part2_summary(configs: dict[str, list[Run]], labels: dict[str, str]) -> list[str]:
    """For the conclusion: per target, the brief sentence of the main configuration that
    reaches the most held-out goals, and part2's headline configuration's rate after it where
    that is another."""
    main = {c: m for c, m in configs.items() if rn_group(m[0]) == "main"}
    out = []
    for best, head in part2_goal_configs(main):
        pb, ph = rn_pooled(main[best]), rn_pooled(main[head])
        text = rn_goal_sentence(best, main[best], pb, brief=True, label=labels[best])
        if best != head:
            text = text[:-1] + esc(f" ({labels[head]}: {rn_rate_txt(ph)}).")
        out.append(text)
    return out


def part2_goal_configs(main: dict[str, list[Run]]) -> list[tuple[str, str]]:
    """Per target of RN_GOALS with an evaluated main configuration: (the one that reaches the
    most held-out goals, part2's headline configuration, else the first), the two alike where
    the headline one is not beaten."""
    out = []
    for key in RN_GOALS:
        cands = {c: rn_pooled(m) for c, m in main.items()
                 if (str(m[0].env.get("scenario")), str(m[0].env.get("mode"))) == key}  # fmt: skip
        cands = {c: p for c, p in cands.items() if p["outcomes"]}
        if not cands:
            continue
        rate = {c: rn_estimate(p)[0] for c, p in cands.items()}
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
