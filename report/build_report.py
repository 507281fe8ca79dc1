"""Build the report from committed files: report/report.md (always) and report/report.pdf (when
the optional `report` extra, markdown + weasyprint, is installed).

Every number in the report is read here from results/ and bench/results/; the prose carries none.

    python report/build_report.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from dqnlib.carracing import action_labels  # noqa: E402
from dqnlib.config import DQNConfig, method_name  # noqa: E402
from dqnlib.runs import read_episodes, rolling_mean  # noqa: E402

REPORT = ROOT / "report"
FIG = REPORT / "figures"


def load(path: Path):
    return json.loads(path.read_text()) if path.is_file() else None


def runs_in(part: str) -> list[Path]:
    base = ROOT / "results" / part
    return (
        sorted(p for p in base.glob("*") if (p / "episodes.csv").is_file()) if base.is_dir() else []
    )


def table(header: list[str], rows: list[list[object]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def fig(name: str, caption: str) -> str:
    if not (FIG / name).is_file():
        return f"*(figure {name} not generated yet: run the notebooks)*"
    return f"![{caption}](figures/{name})\n\n*{caption}*"


def run_summary(run: Path) -> dict:
    eps = read_episodes(run)
    rets = np.array([e["return"] for e in eps])
    roll = rolling_mean(rets, 20)
    full = roll[19:] if len(rets) >= 20 else roll[-1:]
    meta = load(run / "config.json") or {}
    return {
        "episodes": len(eps),
        "frames": int(eps[-1]["frames"]) if eps else 0,
        "steps": int(eps[-1]["steps"]) if eps else 0,
        "wall_min": eps[-1]["wall_time"] / 60 if eps else 0.0,
        "best20": float(full.max()) if len(full) else float("nan"),
        "last20": float(rets[-20:].mean()) if len(rets) else float("nan"),
        "early_stops": int(sum(e["early_stop"] for e in eps)),
        "meta": meta,
        "eval": load(run / "eval.json"),
    }


def part1() -> str:
    runs = runs_in("carracing")
    if not runs:
        return "No CarRacing run is committed yet.\n"
    s = {r.name: run_summary(r) for r in runs}
    rows = []
    for name, x in s.items():
        cfg = DQNConfig.from_dict(x["meta"]["dqn"])
        env = x["meta"]["env"]
        mode = (
            "continuous/" + str(env.get("action_set") or "basic5")
            if env.get("continuous")
            else "discrete"
        )
        if env.get("randomize"):
            mode += ", random colours"
        ev = x["eval"]
        ev_txt = f"{ev['mean']:.1f} ± {ev['std']:.1f}" if ev else "not evaluated"
        rows.append(
            [
                name,
                method_name(cfg),
                mode,
                x["episodes"],
                f"{x['frames']:,}",
                f"{x['wall_min']:.0f}",
                f"{x['best20']:.1f}",
                f"{x['last20']:.1f}",
                ev_txt,
            ]
        )
    out = [
        table(
            [
                "run",
                "method",
                "control",
                "episodes",
                "env frames",
                "wall min",
                "best 20-ep mean",
                "last 20-ep mean",
                "10-scenario mean ± std",
            ],
            rows,
        ),
        "",
    ]
    for name, x in s.items():
        ev = x["eval"]
        if not ev:
            continue
        out.append(
            f"**{name}**, per scenario (greedy policy '{ev.get('policy', 'best')}', full "
            "1000-frame episodes, seeds disjoint from training):\n"
        )
        hdr = [f"S{i + 1}" for i in range(len(ev["static"]["returns"]))]
        hdr += [f"R{i + 1}" for i in range(len(ev["randomized"]["returns"]))]
        vals = [f"{v:.0f}" for v in ev["static"]["returns"] + ev["randomized"]["returns"]]
        out.append(table(hdr, [vals]))
        out.append(
            f"\nStatic colours: mean {ev['static']['mean']:.1f}; random colours: mean "
            f"{ev['randomized']['mean']:.1f}.\n"
        )
        big = load(ROOT / "results" / "carracing" / name / "eval_50.json")
        if big:
            out.append(
                f"Larger check, {len(big['returns'])} tracks: mean {big['mean']:.1f} ± "
                f"{big['std']:.1f} (static colours {big['static']['mean']:.1f}, random colours "
                f"{big['randomized']['mean']:.1f}).\n"
            )
    return "\n".join(out)


def hyperparameters(part: str) -> str:
    runs = runs_in(part)
    if not runs:
        return ""
    metas = {r.name: (load(r / "config.json") or {}) for r in runs}
    keys = list(DQNConfig().to_dict())
    keys.remove("extra")
    rows = [[k] + [json.dumps(m["dqn"].get(k)) for m in metas.values()] for k in keys]
    env_keys = sorted({k for m in metas.values() for k in m.get("env", {})})
    rows += [
        [f"env: {k}"] + [json.dumps(m["env"].get(k)) for m in metas.values()] for k in env_keys
    ]
    return table(["hyperparameter", *metas], rows)


def part2() -> str:
    runs = runs_in("robotnav")
    if not runs:
        return "No robot-navigation run is committed yet.\n"
    rows = []
    for r in runs:
        x = run_summary(r)
        ev = x["eval"] or {}
        env = x["meta"].get("env", {})
        for which in ("best", "final"):
            held = (ev.get(which) or {}).get("held_out")
            default = (ev.get(which) or {}).get("default")
            if not held:
                continue
            rates = [
                f"{100 * held[k + '_rate']:.0f} %" for k in ("success", "collision", "timeout")
            ]
            rows.append(
                [
                    r.name,
                    env.get("scenario"),
                    env.get("mode"),
                    which,
                    x["episodes"],
                    f"{x['steps']:,}",
                    f"{x['wall_min']:.1f}",
                    *rates,
                    held["n"],
                    default["outcomes"][0] if default else "-",
                ]
            )
    return table(
        [
            "run",
            "scenario",
            "observation",
            "policy",
            "episodes",
            "agent steps",
            "wall min",
            "success",
            "collision",
            "timeout",
            "held-out pairs",
            "default start/goal",
        ],
        rows,
    )


def bench() -> str:
    out = []
    for f in sorted((ROOT / "bench" / "results").glob("*.json")):
        out.append(f"- `bench/results/{f.name}`")
    if not out:
        return "No benchmark results are committed yet.\n"
    tables = ROOT / "bench" / "README.md"
    text = tables.read_text() if tables.is_file() else ""
    # Only the goals table of bench/README.md (tables made by bench/make_tables.py); the rest
    # (settings, conditions, per-run tables, profile) stays there.
    body = text.split("## Goals", 1)[1].split("\n## ", 1)[0].strip() if "## Goals" in text else ""
    head = (
        "Measured side by side in one run each; full tables and settings in `bench/README.md`.\n\n"
    )
    return head + (body + "\n\nRaw files:\n" if body else "") + "\n".join(out)


def discussion1() -> str:
    runs = {r.name: run_summary(r) for r in runs_in("carracing")}
    if not runs:
        return ""
    out = []
    evald = {k: v for k, v in runs.items() if v["eval"]}
    if evald:
        best = max(evald, key=lambda k: evald[k]["eval"]["mean"])
        b = evald[best]
        out.append(
            f"Of the evaluated runs, **{best}** scores highest over the 10 scenarios "
            f"({b['eval']['mean']:.1f}). Its best 20-episode training mean was {b['best20']:.1f} "
            f"after {b['frames']:,} env frames, "
            + (
                "above the brief's bar of 200."
                if b["best20"] > 200
                else "below the brief's bar of 200."
            )
        )
    for name, x in evald.items():
        ev = x["eval"]
        env = x["meta"]["env"]
        trained = "random" if env.get("randomize") else "static"
        out.append(
            f"{name} (trained on {trained} colours): static-colour tracks {ev['static']['mean']:.1f}, "
            f"random-colour tracks {ev['randomized']['mean']:.1f}."
        )
    out.append(
        "Training returns overstate evaluation returns for two reasons: the training-only early "
        "stop cuts off episodes once the car is lost (evaluation plays every one of the 1000 "
        "frames), and the best snapshot is chosen on the noisy training mean. A policy that has "
        "only seen the default grey road and green grass reads a recoloured track as a new "
        "input distribution, which is why the random-colour scenarios are much harder for a "
        "policy trained without randomization; training with `randomize=True` exposes the net "
        "to that variation."
    )
    out.append(
        "Wall times are measured with the process's clock and include any time it was paused "
        "(runs that shared the machine with benchmarks were suspended while those measured), so "
        "env frames are the fair measure of each run's budget."
    )
    out.append(
        "**Not yet covered by committed runs.** Each configuration was trained once (one seed), "
        "so differences of a few tens of points between runs are within run-to-run noise. The "
        "plain DQN, Double DQN and Dueling DQN variants and the hyperparameter study (network "
        "depth, replay size, batch size, gamma, epsilon schedule, frame stack, action repeat) "
        "are supported by the code and the notebook's `TRAIN` mode but have no committed run in "
        "this version of the report; the tables above list exactly what was run."
    )
    return "\n\n".join(out)


def discussion2() -> str:
    runs = runs_in("robotnav")
    evals = {r.name: load(r / "eval.json") for r in runs}
    rates = {
        k: max(
            ((v.get(w) or {}).get("held_out") or {}).get("success_rate", 0)
            for w in ("best", "final")
        )
        for k, v in evals.items()
        if v
    }
    if not rates:
        return ""
    out = [
        "Best held-out success rate per run (best of the two saved policies): "
        + ", ".join(f"{k} {100 * v:.0f} %" for k, v in rates.items())
        + "."
    ]
    out.append(
        "With only the border walls, the pose alone is enough: the goal direction and the "
        "heading determine the right turn. With obstacles, a PoseOnly agent cannot see what is "
        "in its way, so it can only learn the layout of the one fixed obstacle set by heart; the "
        "local map gives it the information to steer around obstacles"
        + (
            ", and it is the better of the two on held-out pairs."
            if rates.get("obstacles_map", 0) > rates.get("obstacles_pose", 0)
            else "; on held-out pairs it did not do better here."
        )
        + " Many random start poses cannot avoid a collision at all, "
        "because every default action moves forward and the tightest turn has a fixed radius."
    )
    out.append(
        "Changes that should help: a reward for progress towards the goal (the change in "
        "distance) instead of the raw distance, a slow or turn-in-place action paired with a "
        "small time penalty so that spinning does not pay, the goal distance in the "
        "observation, a curriculum from near to far goals, and more training steps and seeds."
    )
    return "\n\n".join(out)


ENV_CHANGES = (
    "**Environment changes.** CarRacing's own code is unchanged: everything is a wrapper or a "
    "subclass. (1) Observations: grayscale and 84x84 resize (Gymnasium wrappers), frame stacking "
    "(`FrameStackObservation`). (2) Action repeat: each decision is held for `action_repeat` "
    "frames, rewards summed. (3) Continuous mode: a named discrete set of [steer, gas, brake] "
    "vectors (`ACTION_SETS`). (4) Training only: truncation after `early_stop_patience` decisions "
    "in a row with negative reward (after a grace period covering the zoom-in); never at "
    "evaluation. (5) The renderer subclass `FastCarRacing` draws the same pixels faster (byte "
    "equality is tested; it falls back to the stock env if Gymnasium's source differs). The "
    "robot env is our own; every run uses its default rewards, actions and time limit, with "
    "start and goal sampled at random during training (`random_start_goal=True`), as each run's "
    "config.json records."
)


def build() -> str:
    discrete = ", ".join(f"{i} {a}" for i, a in enumerate(action_labels(False, None)))
    sections = [
        "# Deep Q-learning from pixels and for a mobile robot",
        "*Generated by `report/build_report.py` from the committed runs in `results/` and the "
        "benchmarks in `bench/results/`. Figures are written by the notebooks.*",
        "## 1 What was built",
        "One library, `dqnlib`, serves both parts: a validated hyperparameter dataclass, Q-networks "
        "(a configurable convolutional net for frame stacks and an MLP for vectors, each with an "
        "optional dueling head), two replay buffers, the agent with the DQN and Double DQN targets, "
        "one training loop with checkpoints and resume, and the evaluation protocols. The two "
        "notebooks import it and never re-implement it. Methods are switched by two flags: "
        "`double` selects the target of eq. 5 instead of eq. 4, `dueling` the head of eq. 7.",
        "## 2 Methods and implementation",
        "**Targets.** For a batch of transitions the target is "
        "y = r + γ (1 − terminated) · Q(s′, a⋆; θ′), where a⋆ = argmax Q(s′, ·; θ′) for DQN (eq. 4) "
        "and a⋆ = argmax Q(s′, ·; θ) for Double DQN (eq. 5): the online net chooses, the target net "
        "scores, which removes the upward bias of maximising over noisy estimates (a unit test "
        "reproduces the bias on a small MDP). Only true termination stops bootstrapping: a time "
        "limit or the training-only early stop truncates the episode and the target still "
        "bootstraps. The loss is Huber (or MSE, eq. 4 as written) on Q(s, a; θ) − y, gradients are "
        "clipped by global norm, and the target net is copied every `target_update` agent steps "
        "(or Polyak-averaged).",
        "**Dueling head.** The features feed two streams, V(s) and A(s, ·); the head returns "
        "V + A − mean over actions of A (eq. 7), the mean taken per sample over actions only.",
        "**Replay.** Vectors live in a preallocated ring. For image stacks each 84x84 frame is "
        "stored once and the stack is rebuilt at sample time, never across an episode boundary, "
        "reproducing Gymnasium's `FrameStackObservation` exactly (tested); the memory is within "
        "1.1 × N × 84 × 84 bytes for N transitions.",
        "**Exploration.** ε-greedy with ε decayed linearly from `eps_start` to `eps_end` over "
        "`eps_decay_steps` agent steps.",
        fig("carracing_network.png", "Q-networks used for CarRacing (plain and dueling heads)."),
        "## 3 Part I: CarRacing from pixels",
        "### 3.1 Environment and preprocessing",
        "Gymnasium 1.x ships the brief's CarRacing-v2 as `CarRacing-v3`. `make_carracing` exposes "
        "the brief's flags: `continuous` (UseContinuousControl), `randomize` (UseRandomize, the "
        "env's `domain_randomize`), `same_track` (a fixed seed), `frame_stack`, `action_repeat`. "
        "Frames are converted to grayscale and resized to 84x84 with Gymnasium's wrappers; each "
        "decision is repeated for `action_repeat` frames with rewards summed. In discrete mode the "
        f"env's own actions are used ({discrete}); in continuous mode a named discrete set of "
        "[steer, gas, brake] vectors is mapped onto the Box action space. During training only, "
        "an episode may be truncated after a run of decisions with negative reward (recorded in "
        "each run's config); evaluation always plays full 1000-frame episodes. The renderer is a "
        "vectorised subclass of the stock env whose observations are byte-identical to the stock "
        "env's (tested step by step); it falls back to the stock env if Gymnasium's code changes.",
        fig("carracing_observation.png", "A raw frame and the preprocessed stack the agent sees."),
        fig("carracing_epsilon.png", "The exploration schedule."),
        "### 3.2 Results",
        part1(),
        fig(
            "carracing_learning_curves.png",
            "Return per training episode and its 20-episode rolling mean; the dashed line is the "
            "brief's 200 bar.",
        ),
        fig(
            "carracing_eval.png",
            "Returns in the 10 evaluation scenarios (S static, R random colours).",
        ),
        "### 3.3 Discussion",
        discussion1(),
        ENV_CHANGES,
        "### 3.4 Hyperparameters",
        hyperparameters("carracing"),
        "## 4 Part II: robot navigation",
        part2(),
        fig("robotnav_scenarios.png", "The two scenarios."),
        fig("robotnav_learning_curves.png", "Learning curves of the robot runs."),
        fig("robotnav_trajectories.png", "Trajectories from several start/goal pairs."),
        fig(
            "robotnav_rates.png",
            "Success, collision and timeout rates on held-out start/goal pairs.",
        ),
        "### 4.1 Discussion",
        discussion2(),
        "### 4.2 Hyperparameters",
        hyperparameters("robotnav"),
        "## 5 Benchmarks",
        bench(),
    ]
    return "\n\n".join(sections) + "\n"


def main() -> int:
    md = build()
    (REPORT / "report.md").write_text(md)
    print("wrote report/report.md")
    try:
        import markdown
        import weasyprint
    except ImportError:
        print("markdown/weasyprint not installed (pip install -e '.[report]'): no PDF")
        return 0
    html = markdown.markdown(md, extensions=["tables"])
    css = (
        "@page { size: A4; margin: 1.8cm } body { font-family: sans-serif; font-size: 10pt } "
        "table { border-collapse: collapse; font-size: 8pt } td, th { border: 1px solid #999; "
        "padding: 2px 4px } img { max-width: 100% }"
    )
    doc = weasyprint.HTML(string=f"<style>{css}</style>{html}", base_url=str(REPORT))
    pdf = doc.render()
    pdf.write_pdf(REPORT / "report.pdf")
    print(f"wrote report/report.pdf ({len(pdf.pages)} pages)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
