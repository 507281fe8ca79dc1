"""Part I, CarRacing: data.json's ``p1``. Its runs, evaluations and the brief's bar are made
here; the other sections come from their modules (pilot: the action-set pilots; methods: the
comparisons on equal terms; towards900 and levers: the 900 recipe; study: the hyperparameter
study; settings: the settings tables)."""

from __future__ import annotations

import math

import numpy as np

from dqnlib.naming import seed_group

from .bench import kernels_text
from .context import Context
from .goals import GOAL, WINDOW
from .levers import r900_data
from .methods import (
    campaign_table,
    eval_sentences,
    method_sentences,
    method_table,
    q_gap_sentences,
    q_gap_table,
    randomized_data,
)
from .paper import (
    best_agents,
    check,
    contrast_data,
    randomized_check,
    study_checks,
    tail_data,
    variations_table,
    verdict_data,
)
from .pilot import action_set_pilot, mode_scale_sentence
from .runs import (
    METHOD_NAMES,
    Run,
    carracing_evals,
    cell_label,
    colours_of,
    control_of,
    discover,
    eval_groups,
    group_cells,
    inexact_resumes_txt,
    is_study,
    validation_rows,
)
from .settings import env_table, hp_table
from .stats import estimate
from .study import study_spec_data
from .text import ci_txt, code, fmt
from .towards900 import goal900_sentences


def part1_data(ctx: Context) -> dict:
    """data.json's ``p1``: Part I's tables and sentences, from the runs outside the study."""
    from dqnlib.carracing import DEFAULTS

    runs = [r for r in discover(ctx, "carracing") if not is_study(r)]
    cells = group_cells(runs)
    d: dict = {"n_runs": len(runs), "n_cells": len(cells)}
    d["actions"] = actions_table(runs)
    d["pilot"] = action_set_pilot(ctx)
    d["mode_scale"] = mode_scale_sentence(ctx, cells)
    d["runs"] = runs_table(cells)
    d["unfinished"] = unfinished_txt(runs)
    d["eval"] = eval_table(cells)
    d["per_scenario"] = per_scenario_table(cells)
    d["eval_text"] = eval_sentences(cells)
    d["method_text"] = method_sentences(cells)
    d["method_table"] = method_table(cells)
    d["campaign_table"] = campaign_table(cells)
    d["q_text"] = q_gap_sentences(cells)
    d["q_table"] = q_gap_table(cells)
    d["has_validation"] = any(validation_rows(r) for r in runs)
    d["verdict"] = verdict_data(cells)
    d["best"] = best_agents(ctx, cells)
    d["tail"] = tail_data(ctx, d["best"])
    d["contrast"] = contrast_data(ctx)
    d["variations"] = variations_table(ctx)
    d["stopped"] = [r.name for r in runs if not r.completed]
    d["interrupted"] = len([r for r in runs if r.completed and inexact_resumes_txt(r)])
    # every run, but one training right now in this checkout (a checkpoint, budget not reached:
    # never the case in a clean clone or with --committed)
    every = [r for r in discover(ctx, "carracing")
             if r.completed or not (r.path / "checkpoint.pt").is_file()]  # fmt: skip
    goal_head, stopped = goal_head_txt(every)
    missed = [r.name for r in every if not r.last20() > GOAL]
    check(all("action_repeat=2" in n for n in missed),
          "the only CarRacing runs below the brief's bar are study runs at action repeat 2 "
          "(hyperparameter section)", f"below the bar: {missed}")  # fmt: skip
    # the body's sentence follows p1.unfinished, which names the stopped runs (page limit)
    d["goal_text"] = goal_head + "."
    d["goal_conclusion"] = goal_head + "."
    d["train_vs_eval"] = train_vs_eval(runs)
    d["kernels_text"] = kernels_text(ctx, runs)  # the appendix
    d["randomized"] = randomized_data(cells)
    d["randomized_check"] = randomized_check(d["randomized"])
    d["goal900"] = goal900_sentences(ctx, cells)
    d["conclusion"] = (  # the pairwise comparisons stay in the body (page limit)
        [d["goal_conclusion"]]
        + goal900_sentences(ctx, cells, scale=False)
        + [t for t in d["eval_text"] if "is noisy" not in t][:1]
        + d["randomized"]["summary"]
    )
    d["study"] = study_spec_data(ctx)
    d["study"]["checks"] = study_checks(d["study"])
    d["r900"] = r900_data(ctx, runs, d["goal900"], d["study"].get("counts", {}))
    # the study's runs differ from their baseline in one setting each: its own table shows it
    d["hp"] = hp_table(runs, image=True)
    d["env_settings"] = env_table(runs, DEFAULTS)
    d["n_evaluated"] = sum(1 for r in runs if carracing_evals(r))
    return d


def actions_table(runs: list[Run]) -> dict:
    """The discrete actions and those of each action set a continuous run used."""
    from dqnlib.carracing import ACTION_SETS, DISCRETE_ACTIONS

    used = sorted({r.env.get("action_set") or "basic5" for r in runs if r.env.get("continuous")})
    inside = {
        "nothing": (0, 0, 0),
        "left": (-0.6, 0, 0),
        "right": (0.6, 0, 0),
        "gas": (0, 0.2, 0),
        "brake": (0, 0, 0.8),
    }

    def vec(v) -> str:
        return "[" + ", ".join(f"{x:g}" for x in v) + "]"

    rows = [
        [
            "discrete (env's own)",
            "; ".join(f"{i} {n} {vec(inside[n])}" for i, n in enumerate(DISCRETE_ACTIONS)),
        ]
    ]
    rows += [[f"continuous, {name}", "; ".join(f"{i} {vec(v)}"
                                               for i, v in enumerate(ACTION_SETS[name]))]
             for name in used]  # fmt: skip
    return {"header": ["mode / set", "actions: index [steer, gas, brake]"], "rows": rows}


def runs_table(cells: dict[str, list[Run]]) -> dict:
    """One row per cell: its seeds' runs summed or averaged."""
    rows = []
    for members in cells.values():
        r, n = members[0], len(members)
        rows.append(
            [
                r.name if n == 1 else f"{r.campaign}/{seed_group(r.path.name)[0]}-s*",
                METHOD_NAMES[r.method],
                control_of(r),
                colours_of(r),
                ", ".join(str(x.seed) for x in members),
                budget_brief(members),
                f"{sum(x.frames for x in members):,}",
                str(sum(len(x.episodes) for x in members)),
                f"{sum(x.wall_s() for x in members) / 60:.0f}",
                fmt(float(np.mean([x.best20() for x in members])), 0),
                fmt(float(np.mean([x.last20() for x in members])), 0),
            ]
        )
    return {
        "header": [
            "run(s)",
            "method",
            "control",
            "training colours",
            "seeds",
            "agent steps of budget",
            "env frames (sum)",
            "episodes (sum)",
            "wall min (sum)",
            f"best {WINDOW}-ep mean",
            f"last {WINDOW}-ep mean",
        ],
        "rows": rows,
    }


def budget_brief(members: list[Run]) -> str:
    """A setting's budget in a table cell: how many seeds completed it, the stopped ones'
    share (their interruptions are counted in the limitations, not here)."""
    done = [m for m in members if m.completed]
    budgets = sorted({m.budget for m in members if m.budget})
    text = f"{len(done)} of {len(members)} complete" + (
        f" ({budgets[0]:,})" if len(budgets) == 1 else ""
    )
    stopped = [f"s{m.seed} stopped at {m.steps / max(m.budget, 1):.0%}"
               for m in members if not m.completed]  # fmt: skip
    return text + ("; " + ", ".join(stopped) if stopped else "")


def unfinished_txt(runs: list[Run]) -> str:
    """The runs that stopped before their step budget, named, or that none did."""
    unfinished = [r.name for r in runs if not r.completed]
    return (
        f"{len(unfinished)} of {len(runs)} runs stopped before their step budget ("
        + ", ".join(code(n) for n in unfinished)
        + "): their numbers describe a shorter training than the budget in @tab:hp-car and "
        "are labelled as such."
        if unfinished
        else f"All {len(runs)} runs used their full step budget."
    )


def eval_table(cells: dict[str, list[Run]]) -> dict:
    """Per cell and policy: the 10-scenario and the large evaluation, static and random."""
    rows = []
    for cell, members in cells.items():
        policies = sorted(
            {p for r in members for (_, p) in carracing_evals(r)}, key=lambda p: p != "best"
        )
        for pol in policies:
            row = [cell, pol]
            for proto in ("brief", "large"):
                for kind in ("static", "randomized"):
                    g = eval_groups(members, proto, pol, kind)
                    row.append(ci_txt(estimate(g)) if g else "–")
                gs = eval_groups(members, proto, pol, "static")
                gr = eval_groups(members, proto, pol, "randomized")
                # per colour kind: the tracks each of the row's two columns rests on
                row.append(
                    f"{len(gs)} seed{'s' * (len(gs) > 1)} × {len(gs[0])} + {len(gr[0])} tracks"
                    if gs and gr
                    else "–"
                )
            row[0] = cell_label(cell, members)
            rows.append(row)
    return {
        "header": [
            "setting",
            "policy",
            "10-scen. static",
            "10-scen. random",
            "n",
            "large static",
            "large random",
            "n",
        ],
        "rows": rows,
    }


def per_scenario_table(cells: dict[str, list[Run]]) -> dict:
    """One row per cell: each of the brief's 10 scenarios' return averaged over its seeds."""
    per = []
    for cell, members in cells.items():
        evs = [e for r in members if (e := carracing_evals(r).get(("brief", "best")))]
        if not evs:
            continue
        scen = np.mean([e["static"]["returns"] + e["randomized"]["returns"] for e in evs], axis=0)
        scen_txt = [fmt(float(v)) for v in scen]
        per.append([cell_label(cell, members), str(len(evs)), *scen_txt, fmt(float(scen.mean()))])
    return {
        "header": [
            "setting",
            "seeds",
            *(f"S{i}" for i in range(1, 6)),
            *(f"R{i}" for i in range(1, 6)),
            "mean",
        ],
        "rows": per,
    }


def goal_head_txt(runs: list[Run]) -> tuple[str, list[Run]]:
    """How many runs meet the brief's bar (the mean training return over the last WINDOW
    episodes above GOAL), the others named; and the runs among them that stopped early."""
    reached = [r for r in runs if r.last20() > GOAL]
    stopped = [r for r in reached if not r.completed]
    missed = [r for r in runs if r not in reached]
    goal_head = (
        f"{len(reached)} of all {len(runs)} committed CarRacing runs (the comparisons, the "
        f"hyperparameter study and the variations included) meet the brief's bar, a mean "
        f"training return above {GOAL:.0f} over their last {WINDOW} episodes"
        + (" (not: " + ", ".join(f"{code(r.name)}, {fmt(r.last20(), 0)}" for r in missed)
           + ")" if missed else "")
    )  # fmt: skip
    return goal_head, stopped


def train_vs_eval(runs: list[Run]) -> list[str]:
    """Where each run's best rolling training mean falls against its 10-scenario test interval,
    counted (the per-run numbers are in the README table and @tab:eval)."""
    above = inside = below = 0
    for r in runs:
        ev = carracing_evals(r).get(("brief", "best"))
        if not ev or not math.isfinite(r.best20()):
            continue
        e = estimate([ev["static"]["returns"] + ev["randomized"]["returns"]])
        b = r.best20()
        above, inside, below = above + (b > e[2]), inside + (e[1] <= b <= e[2]), below + (b < e[1])
    n = above + inside + below
    if not n:
        return []
    return [
        f"The best {WINDOW}-episode training mean is not a test score: it lies above the run's "
        f"10-scenario interval for {above} of {n} runs, inside it for {inside} and below it for "
        f"{below}. (Runs that validate report the policy chosen on validation tracks; the "
        "others the one at this training mean.)"
    ]
