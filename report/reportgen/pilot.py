"""The action-set pilots (experiments/action_set_pilot.py): a scripted driver through each
action set, for the choice of the 900 recipe's set and, for scale, against the learned cells."""

from __future__ import annotations

from .context import Context
from .goals import FILES
from .runs import Run, eval_groups
from .stats import estimate
from .text import ci_txt, esc, fmt, load, signed


def action_set_pilot_900(ctx: Context) -> str:
    """One sentence on the second pilot (the action sets of the 900 recipe), from its JSON."""
    pilot = load(ctx.results / "carracing" / FILES["action_set_pilot_900"])
    if not isinstance(pilot, dict) or "summary" not in pilot:
        return ""
    shared = pilot["summary"]["shared"]
    best = max(shared, key=lambda k: shared[k]["mean_return"])
    b = shared[best]
    others = ", ".join(
        f"`{k}` {fmt(v['mean_return'], 0)}"
        + (
            f" (paired {signed(-v['paired_diff_from_best']['mean'], 1)} "
            f"[{signed(-v['paired_diff_from_best']['ci95'][1], 1)}, "
            f"{signed(-v['paired_diff_from_best']['ci95'][0], 1)}])"
            if v.get("paired_diff_from_best") else ""
        )
        for k, v in shared.items() if k != best
    )  # fmt: skip
    ref = pilot["summary"]["per_set"].get("exact_continuous")
    text = (
        f"A second pilot for the long training setup (`results/carracing/"
        f"action_set_pilot_900.json`, {b['tracks']} other tracks, faster target speeds in the "
        f"tuning grid) ranks `{best}` first: {ci_txt((b['mean_return'], *b['ci95']))}, laps "
        f"{b['laps_completed_text']}; {others}"
    )
    if ref:
        text += f"; the exact continuous command {fmt(ref['mean_return'], 0)}"
    return text + "."


def action_set_pilot(ctx: Context) -> dict | None:
    """The action-set pilot (experiments/action_set_pilot.py): a scripted driver per set."""
    pilot = load(ctx.results / "carracing" / FILES["action_set_pilot"])
    if not isinstance(pilot, dict) or "summary" not in pilot:
        return None
    shared = pilot["summary"]["shared"]
    rows = []
    for name, v in shared.items():
        diff = v.get("paired_diff_from_best")
        rows.append(
            [
                name,
                ci_txt((v["mean_return"], *v["ci95"])),
                v["laps_completed_text"],
                fmt(v["mean_tiles_fraction"] * 100, 1) + " %",
                "best"
                if diff is None
                else ci_txt((-diff["mean"], *(-x for x in diff["ci95"][::-1]))),
            ]
        )
    best = max(shared, key=lambda k: shared[k]["mean_return"])
    return {
        "table": {
            "header": ["action set", "mean return [95 % CI]", "laps", "tiles",
                       f"minus {best}, same tracks [95 % CI]"],
            "rows": rows,
        },
        "n": shared[best]["tracks"],
        "best": best,
        "conclusion": pilot.get("conclusion", ""),
        "second": action_set_pilot_900(ctx),
    }  # fmt: skip


def mode_scale_sentence(ctx: Context, cells: dict[str, list[Run]]) -> str:
    """For scale: the pilot's scripted driver through each mode's action set against the best
    part1 cell of that mode (standard colours, completed seeds) on the standard-colour tracks of
    the larger test set; '' when either side is missing."""
    pilot = load(ctx.results / "carracing" / FILES["action_set_pilot"])
    if not isinstance(pilot, dict) or "summary" not in pilot:
        return ""
    shared = pilot["summary"]["shared"]
    best: dict[str, tuple] = {}  # mode -> (estimate, cell, seeds, tracks per seed, pilot set)
    for cell, members in cells.items():
        r = members[0]
        if r.campaign != "part1" or r.env.get("randomize"):
            continue
        groups = eval_groups([m for m in members if m.completed], "large", "best", "static")
        pset = r.env.get("action_set") or "basic5" if r.env.get("continuous") else "discrete"
        if not groups or pset not in shared:
            continue
        mode = "continuous" if r.env.get("continuous") else "discrete"
        est = estimate(groups)
        if mode not in best or est[0] > best[mode][0][0]:
            best[mode] = (est, cell.split(" [")[0], len(groups), len(groups[0]), pset)
    if not best:
        return ""
    modes = [m for m in ("discrete", "continuous") if m in best]
    n = shared[best[modes[0]][4]]["tracks"]
    sets = " and ".join(
        f"{ci_txt((shared[best[m][4]]['mean_return'], *shared[best[m][4]]['ci95']))} through "
        f"`{best[m][4]}`" for m in modes)  # fmt: skip
    agents = " and ".join(
        f"{ci_txt(best[m][0])} in {m} mode ({esc(best[m][1])}, {best[m][2]} seed(s) x "
        f"{best[m][3]} tracks)" for m in modes)  # fmt: skip
    return (
        f"For scale, the pilot's scripted driver (privileged car state and track line, no "
        f"learning, {n} pilot tracks) scores {sets}; the best learned settings score {agents} on "
        "the standard-colour tracks of the larger test set (other tracks: a scale, not a bound)."
    )
