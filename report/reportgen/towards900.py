"""The 900 goals (goals.toml: a mean over 100 unseen tracks per colour kind) against the
recipe's completed runs, or an adopted recipe's once one of its runs is complete and tested:
the pooled score with its bootstrap interval, the verdict, its caveats and what limits it.

>>> more_seeds_txt("why", 5, 3), more_seeds_txt("why", 5, 5)
(' (why)', '; 5 seeds, why')
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .context import Context
from .goals import ADOPTED, CAMPAIGNS, FILES, GOAL900
from .laps import lap_analysis_brief, lap_analysis_txt
from .runs import Run, budget_share, discover, inexact_resumes_txt
from .stats import estimate, n_txt
from .text import ci_txt, fmt, load

RECIPE = CAMPAIGNS["recipe"]


def more_seeds_txt(why: str, n_planned: int, n_done: int) -> str:
    """Why an adopted recipe plans more seeds than the goal's 3 (``why``, its ``more_seeds``;
    ``{n}`` in it: the count its spec plans), after the verdict: in brackets after 'only k of
    its n planned seeds are done', or once all are done as '; n seeds, <why>'."""
    why = why.format(n=n_planned)
    return f"; {n_planned} seeds, {why}" if n_done >= n_planned else f" ({why})"


def adopted_stopped_txt(runs: list[Run], kind: str, lever: str) -> str:
    """The adopted recipe's runs that stopped before their budget but were tested: each one's
    score on the 100 test tracks of ``kind``, labelled a stopped run's ('' when none)."""
    parts = []
    for r in runs:
        ev = r.evals.get("eval_200.json") or {}
        if r.completed or kind not in ev:
            continue
        one = estimate([ev[kind]["returns"]])
        parts.append(f"seed {r.seed} (stopped at {budget_share(r):.0%}) {ci_txt(one)} "
                     f"(n = {len(ev[kind]['returns'])} tracks)")  # fmt: skip
    if not parts:
        return ""
    return (f"; the adopted {lever} recipe (`{runs[0].campaign}`), no seed complete yet, "
            "scores as stopped: " + ", ".join(parts))  # fmt: skip


def recipe_runs(ctx: Context, campaign: str, prefix: str) -> list[Run]:
    """The committed runs ``<campaign>/<prefix><seed>`` (the seeds of one recipe)."""
    return [r for r in discover(ctx, "carracing") if r.campaign == campaign
            and r.path.name.startswith(prefix) and r.path.name[len(prefix):].isdigit()]  # fmt: skip


def goal900_verdict(
    kind: str,
    subject: str,
    g: list[list[float]],
    est,
    n_done: int,
    brief: bool = False,
    n_planned: int = 3,
) -> str:
    """One goal's clause: ``subject``'s pooled score over seeds x tracks (``g``, with its
    bootstrap estimate ``est``), the per-seed means, and the verdict: met only with the whole
    interval at or above the goal and every planned seed done (``n_planned``, the count fixed
    in advance: at least the goal's 3), 'above it so far' with fewer seeds. ``brief`` (the
    conclusion): without the per-seed means. Where the interval's low end rounds to the goal,
    the verdict gives it to one decimal (a low end of 899.6 prints as 900 but misses)."""
    goal = GOAL900[kind]
    m, lo, hi = est
    n_planned = max(3, n_planned)
    verdict = (
        ("met" if n_done >= n_planned else "above it so far") if lo >= goal
        else "not settled (the interval straddles it)" if hi >= goal else "missed"
    )  # fmt: skip
    if fmt(lo) == fmt(goal) and lo >= goal:
        verdict += f", narrowly (the interval's low end is {lo:.1f})"
    elif fmt(lo) == fmt(goal) and hi >= goal:
        verdict = f"not settled (the interval straddles it: its low end is {lo:.1f})"
    seeds = "" if brief else "; per seed " + ", ".join(fmt(float(np.mean(x))) for x in g)
    colours = "random-colour" if kind == "randomized" else "static-colour"
    return (
        f"Our {colours} target ({fmt(goal)} on 100 unseen {colours} tracks): {subject} "
        f"scores {ci_txt(est)} ({n_txt(g)}{seeds}): {verdict}"
        + (""
           if n_done >= n_planned
           else f"; only {n_done} of its {n_planned} "
                f"{'planned ' if n_planned > 3 else ''}seeds "
                f"{'is' if n_done == 1 else 'are'} done")
    )  # fmt: skip


def spec_seeds(ctx: Context, spec: Path, prefix: str, closed: bool = False) -> int:
    """How many seeds the campaign spec ``spec`` plans for the runs named ``<prefix><seed>``
    (0 when the spec cannot be read): the count a goal's verdict waits for. A run the spec
    closes (``[closed]``: stopped for good before its budget) can never complete, so it
    counts only with ``closed``; a seed planned in its place counts."""
    from dqnlib.campaign import parse_spec

    try:
        c = parse_spec(spec, results=ctx.results)
    except (OSError, ValueError):
        return 0
    return sum(
        r.name.startswith(prefix)
        and r.name[len(prefix) :].isdigit()
        and (closed or r.name not in c.closed)
        for r in c.runs
    )


def goal900_sentences(
    ctx: Context,
    cells: dict[str, list[Run]],
    scale: bool = True,
    adopted: dict | None = None,
    ref: str = " (@sec-900)",
) -> list[str]:
    """The 900 goals against the recipe campaign's completed runs: per colour kind the pooled
    mean over seeds x 100 test tracks with its two-level bootstrap CI, the per-seed means, and
    whether the goal is met (goal900_verdict). Where a recipe is adopted for the kind
    (``adopted``: kind -> its goals.toml entry, by default ADOPTED) and one of its runs is
    complete and tested, the sentence is that recipe's, the recipe's score given after it.
    With ``scale`` off (the conclusion) a sentence is the verdict alone and points to @sec-900
    for the caveats (resumes, stopped seeds) and the scale, ``ref`` (the README: none)."""
    adopted = ADOPTED if adopted is None else adopted
    out = []
    for members in cells.values():
        done = [r for r in members if r.campaign == RECIPE and r.completed]
        if not done:
            out += goal900_stopped(members)
            continue
        randomized = bool(done[0].env.get("randomize"))
        kind = "randomized" if randomized else "static"
        evs = [e for r in done for e in [r.evals.get("eval_200.json")] if e and kind in e]
        if not evs:
            continue
        g = [e[kind]["returns"] for e in evs]
        # the evaluation table's interval (@tab:eval): the draws follow the data
        base = estimate(g)
        subject = f"`{RECIPE}` trained {'with' if randomized else 'without'} random colours"
        # the conclusion (``scale`` off) gives the verdicts; their caveats stay in @sec-900
        text = goal900_verdict(kind, subject, g, base, len(done), brief=not scale) + (
            goal900_caveats(members, done, kind) if scale else ""
        )
        lap = None
        if kind in adopted:
            recipe = adopted[kind]
            campaign, prefix, lever = recipe["campaign"], recipe["prefix"], recipe["lever"]
            lap_file = recipe.get("lap_analysis")
            a_members = recipe_runs(ctx, campaign, prefix)
            a_done = [r for r in a_members if r.completed]
            a_evs = [e for r in a_done for e in [r.evals.get("eval_200.json")] if e and kind in e]
            if a_evs:
                ga = [e[kind]["returns"] for e in a_evs]
                subject = (f"the recipe with the {lever} lever (`{campaign}`, adopted on "
                           f"{recipe['basis']})" if scale
                           else f"the {lever} recipe (`{campaign}`)")  # fmt: skip
                n_planned = spec_seeds(ctx, ctx.spec(campaign), prefix)
                n_all = spec_seeds(ctx, ctx.spec(campaign), prefix, closed=True)
                text = (
                    goal900_verdict(kind, subject, ga, estimate(ga),
                                    len(a_done), brief=not scale, n_planned=n_planned)
                    + (more_seeds_txt(recipe["more_seeds"], n_planned, len(a_done))
                       if scale and n_all > 3 and "more_seeds" in recipe else "")
                    + (goal900_caveats(a_members, a_done, kind, campaign) if scale else "")
                    + (f"; `{RECIPE}` scores {ci_txt(base)} ({n_txt(g)})" if scale else "")
                )  # fmt: skip
                done, evs, lap = a_done, a_evs, lap_file
            else:
                text += adopted_stopped_txt(a_members, kind, lever)
                lap = lap_file  # its replay names the runs it holds, stopped ones labelled
        out.append(text + "." + (goal900_scale(ctx, done, evs, kind, lap) if scale else ref))
    return out


def goal900_caveats(members: list[Run], done: list[Run], kind: str, campaign: str = RECIPE) -> str:
    """What the goal's number leaves out or rests on: each completed seed's inexact resumes,
    and each stopped seed of ``campaign`` among ``members`` that was tested (left out of the
    number, its own score given as a stopped run's, as goal900_stopped does)."""
    text = "".join(
        f"; seed {r.seed} {inexact_resumes_txt(r)}" for r in done if inexact_resumes_txt(r)
    )
    for r in members:
        ev = r.evals.get("eval_200.json") or {}
        if r.campaign != campaign or r.completed or kind not in ev:
            continue
        one = estimate([ev[kind]["returns"]])
        text += (
            f"; seed {r.seed}, stopped at {r.steps:,} of {r.budget:,} steps, is left out "
            f"(it scores {ci_txt(one)} as it stopped)"
        )
    return text


def goal900_stopped(members: list[Run]) -> list[str]:
    """A goal's sentence where no run of the recipe completed its budget but a stopped one was
    evaluated: its score, labelled as a stopped single run, never as the goal's measurement."""
    out = []
    for r in members:
        ev = r.evals.get("eval_200.json") or {}
        randomized = bool(r.env.get("randomize"))
        kind = "randomized" if randomized else "static"
        if r.campaign != RECIPE or r.completed or kind not in ev:
            continue
        g = [ev[kind]["returns"]]
        colours = "random-colour" if randomized else "static-colour"
        out.append(
            f"Our {colours} target ({fmt(GOAL900[kind])} on 100 unseen {colours} tracks): "
            f"no run of `{RECIPE}` trained {'with' if randomized else 'without'} random "
            f"colours has completed its budget. `{r.name}`, stopped at {r.steps:,} of "
            f"{r.budget:,} steps, scores {ci_txt(estimate(g))} on "
            f"them ({n_txt(g)}): a shorter training than the recipe's, not the goal's measurement."
        )
    return out


def goal900_scale(
    ctx: Context, done: list[Run], evs: list[dict], kind: str, lap: str | None = None
) -> str:
    """What limits the 900 runs' score: how many test episodes ended before the 1000-frame
    limit, (standard colours) the lap analyses (the recipe's, then ``lap``, the adopted
    recipe's file), and the action-set pilot's scripted driver through the runs' action set,
    for scale."""
    lengths = [x for e in evs for x in e[kind].get("lengths", [])]
    limit = 1000 / max(1, int(done[0].env.get("action_repeat", 4)))  # decisions per episode
    text = ""
    if lengths:
        early = sum(x < limit for x in lengths)
        text += (f" {early} of its {len(lengths)} test episodes end before the 1000-frame "
                 "limit (a finished lap, or the car off the playfield); the others run out of "
                 "time.")  # fmt: skip
        if kind == "static":
            text += lap_analysis_txt(ctx, brief=bool(lap)) + (
                lap_analysis_brief(ctx, lap) if lap else ""
            )
        elif lap:
            text += lap_analysis_brief(ctx, lap, kind)
    pilot = load(ctx.results / "carracing" / FILES["action_set_pilot_900"])
    aset = done[0].env.get("action_set")
    if kind == "static" and isinstance(pilot, dict) and aset:
        b = pilot.get("summary", {}).get("shared", {}).get(aset)
        ref = pilot.get("summary", {}).get("per_set", {}).get("exact_continuous")
        if b:
            text += (f" For scale, the pilot's scripted driver (privileged state, no learning, "
                     f"{b['tracks']} other tracks) scores {ci_txt((b['mean_return'], *b['ci95']))}"
                     f" through `{aset}`"
                     + (f" and {fmt(ref['mean_return'], 0)} with the exact continuous command"
                        if ref else "")
                     + ": a scale, not a bound.")  # fmt: skip
    return text
