"""experiments/lap_analysis.py's replays of test episodes: how many finished with every tile,
left tiles behind or never came round in time, and why a lap that misses a tile runs on."""

from __future__ import annotations

import numpy as np

from dqnlib.naming import seed_group

from .context import Context
from .goals import FILES
from .runs import budget_share, discover
from .text import code, fmt, load, pct


def lap_kinds(data: dict) -> tuple[list[dict], dict[str, list[dict]]]:
    """A lap analysis's replayed episodes, and them grouped by the kind of their end."""
    eps = [e for r in data["runs"] for e in r["episodes"]]
    kinds = {k: [e for e in eps if e["kind"] == k]
             for k in ("finished", "off playfield", "left tiles", "slow", "other")}  # fmt: skip
    return eps, kinds


def recipe_seeds_txt(runs: list[str]) -> str:
    """Run names ``<campaign>/<prefix><seed>`` of one recipe as its seeds, else the names.

    >>> recipe_seeds_txt(["c/x-s0", "c/x-s1", "c/x-s2"])
    "the adopted recipe's seeds 0, 1 and 2"
    >>> recipe_seeds_txt(["c/x-s1"])
    "the adopted recipe's seed 1"
    >>> recipe_seeds_txt(["c/x-s0", "d/y-s1"])
    '`c/x-s0`, `d/y-s1`'
    """
    parts = [seed_group(r) for r in runs]
    if any(seed is None for _, seed in parts) or len({group for group, _ in parts}) != 1:
        return ", ".join(code(r) for r in runs)
    seeds = [str(seed) for _, seed in parts]
    listed = seeds[0] if len(seeds) == 1 else ", ".join(seeds[:-1]) + " and " + seeds[-1]
    return f"the adopted recipe's seed{'s' if len(seeds) > 1 else ''} {listed}"


def lap_kinds_txt(kinds: dict[str, list[dict]]) -> str:
    """The kinds of end of replayed episodes (lap_kinds), as one clause."""
    off, other = len(kinds["off playfield"]), len(kinds["other"])
    return (f"{len(kinds['finished'])} finished with every tile, {len(kinds['left tiles'])} "
            f"left tiles behind, {len(kinds['slow'])} never came round in time"
            + (f", {off} left the playfield" if off else "")
            + (f", {other} came round with every tile yet ran on" if other else ""))  # fmt: skip


def tile0_txt(at_reset: int, n: int) -> str:
    """Why a lap that misses a tile runs on: the resets that leave tile 0 visited."""
    return (
        f"{at_reset} of the {n} resets leave tile 0 visited, so CarRacing-v3's 95 % lap "
        "check never fires (Gymnasium issue #1269) and a lap that misses a tile drives on "
        "to the limit, which the `tile_skip` lever (@tab:levers) answers in training."
    )


def lap_analysis_brief(ctx: Context, file: str, kind: str = "static") -> str:
    """The kinds of end in the adopted recipe's lap analysis (results/carracing/<file>), in
    one sentence after lap_analysis_txt's (static colours) or on its own (random colours, a
    run stopped before its budget labelled so); '' when the file is missing."""
    data = load(ctx.results / "carracing" / file)
    if not isinstance(data, dict) or not data.get("runs"):
        return ""
    eps, kinds = lap_kinds(data)
    names = recipe_seeds_txt([r["run"] for r in data["runs"]])
    if kind == "static":
        lead = f" Replayed the same way, the {len(eps)} test episodes of {names}: "
    else:
        runs = {f"{r.campaign}/{r.path.name}": r for r in discover(ctx, "carracing")}
        stopped = [runs[x["run"]] for x in data["runs"]
                   if x["run"] in runs and not runs[x["run"]].completed]  # fmt: skip
        label = ", ".join((f"seed {r.seed} " if len(data["runs"]) > 1 else "")
                          + f"stopped at {budget_share(r):.0%}" for r in stopped)  # fmt: skip
        label = f" ({label})" if label else ""
        lead = (f" {code('experiments/lap_analysis.py')} replays the {len(eps)} random-colour "
                f"test episodes of {names}{label}: ")  # fmt: skip
    return lead + lap_kinds_txt(kinds) + "."


def lap_analysis_txt(ctx: Context, brief: bool = False) -> str:
    """What experiments/lap_analysis.py found in the replayed static test episodes: how many
    finished, left tiles behind on their first pass, or never came round, and how many resets
    left tile 0 visited (which keeps CarRacing-v3's 95 % lap check from ever firing). ``brief``
    (where the adopted recipe's replay follows): the counts alone, without the agreement with
    the test's returns and the first-pass details."""
    data = load(ctx.results / "carracing" / FILES["lap_analysis"])
    if not isinstance(data, dict) or not data.get("runs"):
        return ""
    rs = data["runs"]
    eps, kinds = lap_kinds(data)
    left = kinds["left tiles"]
    at_reset = sum(0 in e["visited_at_reset"] for e in eps)
    off = len(kinds["off playfield"])
    if brief:
        camps = ", ".join(code(c) for c in sorted({r["run"].split("/")[0] for r in rs}))
        return (
            f" {code('experiments/lap_analysis.py')} replays the {len(eps)} static test "
            f"episodes of {camps}: {lap_kinds_txt(kinds)}; {tile0_txt(at_reset, len(eps))}"
        )
    cover = np.median([e["first_pass_tiles"] for e in left]) if left else None
    run = np.median([e["longest_missed_run"] for e in left]) if left else None
    names = ", ".join(code(r["run"]) for r in rs)
    same = sum(r.get("returns_equal_to_eval_200", 0) for r in rs)
    replay = np.mean([e["return"] for e in eps])
    test = np.mean([r["eval_200_mean"] for r in rs])
    agree = (
        "every return equal to its test's"
        if same == len(eps)
        else f"{same} of {len(eps)} returns equal to the test's, mean {fmt(replay)} against "
        f"{fmt(test)}"
    )
    out = (
        f" {code('experiments/lap_analysis.py')} replays the {len(eps)} static test "
        f"episodes of {names} ({agree}) and follows the tiles: "
        f"{len(kinds['finished'])} finished with every tile, {len(left)} came round having "
        "left tiles behind"
    )
    if left:
        out += (
            f" (median {pct(cover)} of the tiles at the first pass, the longest run of "
            f"missed tiles {fmt(run)} tiles in the median)"
        )
    out += (f", {len(kinds['slow'])} never came round in time"
            + (f", {off} left the playfield" if off else "")
            + (f" and {len(kinds['other'])} came round with every tile yet ran on"
               if kinds["other"] else "")
            + f". {tile0_txt(at_reset, len(eps))}")  # fmt: skip
    return out
