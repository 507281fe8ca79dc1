"""Measure the RobotNav env changes and write ``env_changes.json`` (read by the report).

    python results/robotnav/make_env_changes.py measure   # slow part -> env_measurements.json
    python results/robotnav/make_env_changes.py write     # env_changes.json from it + eval.json

Every number is computed here by the repository's code: the winnable fraction of start/goal
pairs (independent searches of :mod:`dqnlib.robotnav_eval`), hand-written baselines, the
previous committed policies on the old and new samplers, env speed (``bench/robotnav_speed.py``
on the old and the new env, same process), and the trained runs' held-out evaluations.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT))

import gymnasium as gym  # noqa: E402

import robotnav_env  # noqa: E402, F401
from dqnlib.robotnav_eval import (  # noqa: E402
    evaluate_rates,
    goal_seeking_policy,
    rotate_goal_seeking_policy,
    search_path,
    survives_exhaustive,
    wilson,
)

MEASURE = HERE / "env_measurements.json"
OLD_RUNS_COMMIT = "b96e9a3"  # the last commit holding the previous runs (brief's env settings)
OUT = HERE / "env_changes.json"
N_PAIRS = 500
PAIR_SEEDS = range(5_000_000, 5_000_000 + N_PAIRS)  # neither training nor held-out eval seeds


def ci(k: int, n: int) -> str:
    lo, hi = wilson(k, n)
    return f"{k / n:.1%} [{lo:.1%}, {hi:.1%}] (n={n})"


def winnability(scenario: str, actions: str, checked: bool, search: int) -> dict:
    env = gym.make(
        "RobotNav-v0",
        scenario=scenario,
        actions=actions,
        random_start_goal=True,
        check_winnable=checked,
    )
    doomed, found, tried = 0, 0, 0
    for k, seed in enumerate(PAIR_SEEDS):
        _, info = env.reset(seed=seed)
        if not survives_exhaustive(env, info["pose"], depth=10):
            doomed += 1
        if k < search:
            tried += 1
            found += search_path(env, info["pose"], info["goal"]) is not None
    return {"n": N_PAIRS, "doomed_10_steps": doomed, "searched": tried, "path_found": found}


def reward_spread(**env_kwargs) -> float:
    """Mean (over 500 sampled states, empty scenario) of the gap between the best and the worst
    action's one-step reward (non-terminal steps): how clearly the per-step reward tells the
    actions apart."""
    env = gym.make("RobotNav-v0", random_start_goal=True, actions="rotate", **env_kwargs)
    u = env.unwrapped
    gaps = []
    for seed in PAIR_SEEDS:
        _, info = env.reset(seed=seed)
        rewards = []
        for a in range(u.action_space.n):
            u.teleport(info["pose"], info["goal"])
            _, r, terminated, _, _ = u.step(a)
            if not terminated:  # a crash or the goal is the terminal reward, not the shaping
                rewards.append(r)
        gaps.append(max(rewards) - min(rewards))
    return float(sum(gaps) / len(gaps))


def speed(bench: list[str]) -> list[dict]:
    out = subprocess.run(
        [sys.executable, *bench, "--steps", "20000"], capture_output=True, text=True, check=True
    )
    return [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]


def _old_run(run: str, tmp: Path) -> Path:
    """The previous committed run ``run`` (config.json, model.pt) extracted from git."""
    d = tmp / run
    d.mkdir(parents=True, exist_ok=True)
    for f in ("config.json", "model.pt"):
        blob = subprocess.run(
            ["git", "show", f"{OLD_RUNS_COMMIT}:results/robotnav/{run}/{f}"],
            cwd=ROOT,
            capture_output=True,
            check=True,
        ).stdout
        (d / f).write_bytes(blob)
    return d


def _save(res: dict) -> None:
    MEASURE.write_text(json.dumps(res, indent=1) + "\n")


def measure() -> dict:
    """Every measurement not yet in env_measurements.json (delete a key to redo it)."""
    import tempfile

    res: dict = json.loads(MEASURE.read_text()) if MEASURE.exists() else {}
    for sc in ("empty", "obstacles"):
        for key, acts, checked, search in (
            (f"old_sampler|{sc}", "default", False, 0),
            (f"new_sampler|{sc}|default", "default", True, 200),
            (f"new_sampler|{sc}|rotate", "rotate", True, 200),
        ):
            if key not in res:
                res[key] = winnability(sc, acts, checked, search=search)
                _save(res)
                print(key, res[key], flush=True)
    base = {"name": "robotnav", "scenario": "empty", "random_start_goal": True}
    for label, acts, pol in (
        ("default", "default", goal_seeking_policy),
        ("rotate", "rotate", rotate_goal_seeking_policy),
    ):
        key = f"goal_seeker|empty|{label}"
        if key not in res:
            ev = evaluate_rates(pol, {**base, "actions": acts}, PAIR_SEEDS)
            res[key] = {
                k: ev[k]
                for k in ("n", "success_rate", "collision_rate", "timeout_rate", "mean_steps")
            }
            _save(res)
            print(key, res[key], flush=True)
    from dqnlib.runs import load_json, load_policy

    with tempfile.TemporaryDirectory() as tmp:
        for run in ("empty_pose", "obstacles_pose", "obstacles_map"):
            if f"previous_policy|{run}|new_sampler" in res:
                continue
            d = _old_run(run, Path(tmp))
            env_cfg = load_json(d / "config.json")["env"]
            pol = load_policy(d, "best", device="cpu")
            for label, checked in (("old_sampler", False), ("new_sampler", True)):
                ev = evaluate_rates(pol, {**env_cfg, "check_winnable": checked}, PAIR_SEEDS)
                res[f"previous_policy|{run}|{label}"] = {
                    k: ev[k] for k in ("n", "success_rate", "collision_rate", "timeout_rate")
                }
            _save(res)
            print(run, res[f"previous_policy|{run}|new_sampler"], flush=True)
    if "reward_spread|brief" not in res:
        res["reward_spread|brief"] = reward_spread()
        res["reward_spread|progress"] = reward_spread(
            distance_scale=0.0, progress_scale=10.0, time_penalty=0.05
        )
        _save(res)
    if "speed_new" not in res:
        with tempfile.TemporaryDirectory() as tmp:
            res["speed_old"] = speed([str(_old_bench(Path(tmp)))])
        res["speed_new"] = speed([str(ROOT / "bench" / "robotnav_speed.py")])
        _save(res)
    return res


def _old_bench(tmp: Path) -> Path:
    """The previous env package and its speed bench, extracted from git into ``tmp``."""
    files = [f"robotnav_env/{f}" for f in ("__init__.py", "env.py", "scenarios.py")]
    for f in [*files, "bench/robotnav_speed.py"]:
        out = tmp / f
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_bytes(
            subprocess.run(
                ["git", "show", f"{OLD_RUNS_COMMIT}:{f}"], cwd=ROOT, capture_output=True, check=True
            ).stdout
        )
    return tmp / "bench" / "robotnav_speed.py"


def _held_out(run_dir: Path, which: str = "best") -> dict | None:
    p = run_dir / "eval.json"
    if not p.exists():
        return None
    return json.loads(p.read_text())[which]["held_out"]


def _steps(name: str) -> str:
    """Agent steps trained, and the budget when the run stopped early."""
    import csv

    with open(HERE / name / "episodes.csv") as f:
        done = int(list(csv.DictReader(f))[-1]["steps"])
    budget = json.loads((HERE / name / "config.json").read_text())["total_steps"]
    return f"{done // 1000}k steps" + (
        f" of {budget // 1000}k (stopped)" if done < budget - 1000 else ""
    )


def _rates(name: str) -> str:
    """Held-out success (Wilson 95 %), collision and timeout rates of both saved policies."""
    out = []
    for which in ("best", "final"):
        h = _held_out(HERE / name, which)
        if h is None:
            return "not run"
        oc = h["outcomes"]
        n = len(oc)
        out.append(
            f"{which} policy: success {ci(oc.count('success'), n)}, collision "
            f"{oc.count('collision') / n:.1%}, timeout {oc.count('timeout') / n:.1%}"
        )
    return "; ".join(out)


def _pooled(names: list[str], which: str = "best") -> str:
    k = n = runs = 0
    for name in names:
        h = _held_out(HERE / name, which)
        if h is None:
            continue
        runs += 1
        k += h["outcomes"].count("success")
        n += len(h["outcomes"])
    return f"{ci(k, n)}, {runs} seed(s)" if n else "not run"


def _lever_runs(value: str) -> list[str]:
    """part2_levers' finished runs of one value, e.g. 'map_size=15' (config.json: completed)."""
    out = []
    for d in sorted((HERE / "part2_levers").glob(f"{value}-double_dueling-obstacles_map-s*")):
        meta = json.loads((d / "config.json").read_text()) if (d / "config.json").exists() else {}
        if meta.get("completed") and (d / "eval.json").exists():
            out.append(f"part2_levers/{d.name}")
    return out


def _both(names: list[str]) -> str:
    return f"best {_pooled(names, 'best')} / final {_pooled(names, 'final')}"


def _seeds(config: str) -> list[str]:
    """The part2 campaign's runs of one configuration, finished ones only (config.json says
    completed), so a pooled number never includes a run still training."""
    out = []
    for d in sorted((HERE / "part2").glob(f"{config}-s[0-9]*")):
        meta = json.loads((d / "config.json").read_text()) if (d / "config.json").exists() else {}
        if meta.get("completed"):
            out.append(f"part2/{d.name}")
    return out


def write() -> list[dict]:
    m = json.loads(MEASURE.read_text())
    ch: list[dict] = []
    old_e, old_o = m["old_sampler|empty"], m["old_sampler|obstacles"]
    new = {k: v for k, v in m.items() if k.startswith("new_sampler")}
    ch.append(
        {
            "change": "Sampled start/goal pairs are winnable: a start heading from which every "
            "action sequence collides is redrawn (forward-only arcs: a straight run then a full "
            "turning circle must fit), and the goal must lie in the start's free-space component",
            "why": "uniform headings put the robot facing a wall or obstacle it cannot avoid "
            "with a 0.67 m minimum turning radius, capping success before any learning",
            "before": f"old sampler, brief's actions: all 3^10 ten-step sequences collide from "
            f"{ci(old_e['doomed_10_steps'], old_e['n'])} of starts (empty), "
            f"{ci(old_o['doomed_10_steps'], old_o['n'])} (obstacles)",
            "after": "; ".join(
                f"{k.split('|', 1)[1]}: doomed {v['doomed_10_steps']}/{v['n']}, independent A* "
                f"drove the real env into the goal for {v['path_found']}/{v['searched']}"
                for k, v in new.items()
            ),
        }
    )
    ch.append(
        {
            "change": "Explicit start/goal in reset options (or the constructor) that fail the "
            "check raise a ValueError saying why; reset(options={'allow_unwinnable': True}) or "
            "check_winnable=False accept them",
            "why": "hard cases and collision tests need such pairs on purpose, silently "
            "unwinnable evaluation pairs should not exist",
            "before": "accepted silently",
            "after": "ValueError naming the pair, the actions, the reason and both switches",
        }
    )
    gd, gr = m["goal_seeker|empty|default"], m["goal_seeker|empty|rotate"]
    n = gd["n"]
    ch.append(
        {
            "change": "Optional turn-in-place actions: actions='rotate' adds (v, omega) = (0, +3) "
            "and (0, -3) rad/s to the brief's three forward actions (the default stays the "
            "brief's three)",
            "why": "forward-only arcs cannot turn round near a wall; turning on the spot makes "
            "every collision-free start winnable",
            "before": "hand-written goal seeker, empty scenario, brief's actions: success "
            + ci(round(gd["success_rate"] * n), n),
            "after": "same idea with rotation on the spot: success "
            + ci(round(gr["success_rate"] * gr["n"]), gr["n"]),
        }
    )
    ab = {
        "progress": ("empty_pose", "ablation/empty_pose_brief_reward_s0"),
        "rotate": ("empty_pose", "ablation/empty_pose_default_actions_s0"),
        "frame": ("ablation/obstacles_map_robot_100k", "ablation/obstacles_map_world_93k"),
    }
    creep = ("ablation/obstacles_map_creep_91k", "ablation/obstacles_map_robot_100k")
    if all(_held_out(HERE / r) for r in creep):
        new_r, old_r = creep
        ch.append(
            {
                "change": "Optional creeping turns: actions='creep' adds (v, omega) = (0.25 m/s, "
                "+-2.5 rad/s), a 0.1 m turning radius, to the brief's three actions; the "
                "obstacle runs with the local map use it instead of turning on the spot",
                "why": "with turning on the spot the greedy policy got stuck: it stood still "
                "alternating left and right turns until the time limit (that costs only the "
                "time penalty); a creeping turn always moves, so dithering ends in progress "
                "or in a collision the agent learns to avoid",
                "before": f"actions='rotate' ({old_r}, 100k steps): {_rates(old_r)}",
                "after": f"actions='creep' ({new_r}, seed 0, {_steps(new_r)}): {_rates(new_r)}; "
                f"the same seed stopped at 65k steps (ablation/obstacles_map_creep_65k): "
                f"{_rates('ablation/obstacles_map_creep_65k')}",
            }
        )
    if all(_held_out(HERE / r) for r in ab["frame"]):
        new_r, old_r = ab["frame"]
        ch.append(
            {
                "change": "Optional robot-frame observations (frame='robot'): the goal direction "
                "relative to the heading (ahead, left) instead of the world frame, and the local "
                "map rotated with the robot (row 0 ahead; a cell is occupied when a wall or "
                "obstacle is within half a cell of its centre); the default stays the brief's "
                "world frame",
                "why": "in the world frame the network must learn the rotation between the map, "
                "the goal direction and the heading for every heading; in the robot frame the "
                "same situation always looks the same",
                "before": f"world frame, obstacles, PoseAndLocalMapInline, actions='rotate' "
                f"({old_r}, {_steps(old_r)}): {_rates(old_r)}",
                "after": f"robot frame, same settings ({new_r}, {_steps(new_r)}): {_rates(new_r)}",
            }
        )
    if "reward_spread|brief" in m:
        ch.append(
            {
                "change": "Optional progress reward and time penalty: per step "
                "-distance_scale*d + progress_scale*(d_prev - d) - time_penalty; the trained "
                "runs use distance_scale=0, progress_scale=10, time_penalty=0.05 (the defaults "
                "0.01, 0, 0 give the brief's reward, which stays available)",
                "why": "the brief's -0.01*distance barely changes from one action to another, "
                "so a step says little about which action was better; the distance decrease "
                "does, and the time penalty makes waiting cost something",
                "before": "brief's reward: mean gap between the best and the worst action's "
                f"one-step reward {m['reward_spread|brief']:.4f} (500 sampled states)",
                "after": f"progress reward: {m['reward_spread|progress']:.3f} (same states); "
                "not compared with trained agents (compute)",
            }
        )
    if all(_held_out(HERE / r) for r in ab["progress"]):
        new_r, old_r = ab["progress"]
        ch.append(
            {
                "change": "Optional progress reward and time penalty: per step "
                "-distance_scale*d + progress_scale*(d_prev - d) - time_penalty; the trained "
                "runs use distance_scale=0, progress_scale=10, time_penalty=0.05 (defaults 0.01, "
                "0, 0 give the brief's reward)",
                "why": "the brief's -0.01*distance is nearly flat per step, so it hardly says "
                "which way is better; distance decrease does, and the time penalty stops "
                "turning on the spot for ever",
                "before": f"brief reward ({old_r}): held-out success {_pooled([old_r])}",
                "after": f"progress reward ({new_r}): held-out success {_pooled([new_r])}",
            }
        )
    if all(_held_out(HERE / r) for r in ab["rotate"]):
        new_r, old_r = ab["rotate"]
        ch.append(
            {
                "change": "Trained agent with and without the turn-in-place actions",
                "why": "measured with DQN, not only with the hand-written policy",
                "before": f"brief's 3 actions ({old_r}): held-out success {_pooled([old_r])}",
                "after": f"actions='rotate' ({new_r}): held-out success {_pooled([new_r])}",
            }
        )
    prev = {k: v for k, v in m.items() if k.startswith("previous_policy")}
    if prev:
        runs = sorted({k.split("|")[1] for k in prev})
        ch.append(
            {
                "change": "Previous committed runs (empty_pose, obstacles_pose, obstacles_map: "
                "brief's actions and reward, world frame, old sampler, one seed) replaced by "
                "runs of the new settings, three seeds each, on the campaign runner "
                "(experiments/part2.toml, results/robotnav/part2/; the policy reported is the "
                "best validated one)",
                "why": "they were trained on pairs that could not be won, with 100 evaluation "
                "pairs and one seed",
                "before": "; ".join(
                    f"{r} on old-sampler pairs: success "
                    f"{prev[f'previous_policy|{r}|old_sampler']['success_rate']:.1%}"
                    for r in runs
                ),
                "after": "; ".join(
                    f"{r} (same policy) on winnable pairs: "
                    f"{prev[f'previous_policy|{r}|new_sampler']['success_rate']:.1%}"
                    for r in runs
                )
                + "; new runs, held-out success pooled over seeds: empty PoseOnly "
                + _both(_seeds("40k-double_dueling-empty_pose"))
                + "; obstacles PoseAndLocalMapInline "
                + _both(_seeds("double_dueling-obstacles_map"))
                + "; obstacles PoseOnly "
                + _both(_seeds("40k-double_dueling-obstacles_pose")),
            }
        )

    def sp(rows):
        return ", ".join(
            f"{r['mode']}/{r['scenario']} {r['steps_per_s'] / 1000:.1f}k" for r in rows
        )

    for value, change, why in (
        (
            "map_size=15",
            "Local map of 15 x 15 cells (a 3.75 m window) instead of the default 11 "
            "x 11 (2.75 m), tried (the default and the main runs keep 11 x 11)",
            "to see obstacles earlier",
        ),
        (
            "map_resolution=0.4",
            "Local map cells of 0.4 m (a 4.4 m window, coarser) instead of "
            "the default 0.25 m, tried (the default and the main runs keep 0.25 m)",
            "to see further with the same 121 inputs",
        ),
    ):
        lever = _lever_runs(value)
        if not lever:
            continue
        seeds = sorted(int(n.rsplit("-s", 1)[1]) for n in lever)
        base = [f"part2/double_dueling-obstacles_map-s{k}" for k in seeds]
        if not all(_held_out(HERE / b) for b in base):
            continue
        ch.append(
            {
                "change": change,
                "why": why,
                "before": "obstacles, PoseAndLocalMapInline, default map (part2, seeds "
                f"{', '.join(map(str, seeds))}): held-out success {_both(base)}",
                "after": f"{value} (part2_levers, same seeds): held-out success {_both(lever)}",
            }
        )
    if "speed_old" in m:
        ch.append(
            {
                "change": "Faster steps: one pymunk step of the whole 0.1 s arc when no wall or "
                "obstacle is within reach of the step (a pymunk nearest-point query), else the "
                "10 sub-steps as before; local map from index ranges of each obstacle instead of "
                "full-grid array tests (same cells, checked against a brute-force reference)",
                "why": "keep PoseOnly >= 20k and local-map >= 10k steps/s on one core while "
                "adding the winnability check to every sampled reset",
                "before": "steps/s, random actions, one core: " + sp(m["speed_old"]),
                "after": "steps/s, random actions, one core: "
                + sp(m["speed_new"])
                + (f" ({m['speed_note']})" if "speed_note" in m else ""),
            }
        )
    ch.append(
        {
            "change": "Constructor types are strict: booleans (random_start_goal, "
            "check_winnable, render_local_map, reset options random/allow_unwinnable) must be "
            "bools, integers (map_size, render_size) ints, numbers real and finite",
            "why": "random_start_goal='no' or map_size=11.0 used to be accepted or cast",
            "before": "bool('no') == True accepted; render_size=480.5 cast to 480",
            "after": "ValueError naming the argument, the value, its type and what is allowed",
        }
    )
    ch.append(
        {
            "change": "teleport(pose, goal) method for searches: puts the robot anywhere, "
            "unchecked",
            "why": "the independent winnability searches branch from arbitrary poses",
            "before": "none",
            "after": "used by dqnlib.robotnav_eval.search_path / survives_exhaustive",
        }
    )
    OUT.write_text(json.dumps(ch, indent=1) + "\n")
    return ch


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "write"
    if what == "measure":
        measure()
    write()
    print(json.dumps(json.loads(OUT.read_text()), indent=1))
