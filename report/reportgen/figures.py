"""The report's figures, drawn into ``ctx.figures`` (the notebooks' figures are read from
there): each function returns the path the template cites (figures/<name>), None where it has
nothing to draw; figure() turns that into data.json's {file, missing}."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .context import Context
from .goals import CAMPAIGNS, GOAL, WINDOW
from .runs import Run, control_of, eval_groups, group_cells, rolling, validation_rows
from .stats import estimate


def savefig(ctx: Context, fig, name: str, rect=None) -> str:
    """Write ``fig`` to ``ctx.figures``/<name> (no software tag: the same bytes each build);
    ``rect``: the part of the figure tight_layout fills (room below for a legend)."""
    ctx.figures.mkdir(parents=True, exist_ok=True)
    fig.tight_layout(rect=rect)
    fig.savefig(ctx.figures / name, dpi=150, metadata={"Software": None})
    import matplotlib.pyplot as plt

    plt.close(fig)
    return f"figures/{name}"


def figure(ctx: Context, path: str | None, fallback: str) -> dict:
    """data.json's entry for a figure: its file where it exists, else ``fallback``'s line."""
    ok = path is not None and (ctx.report / path).is_file()
    return {"file": path if ok else None, "missing": None if ok else fallback}


def notebook_figure(ctx: Context, name: str) -> dict:
    """A figure the notebooks draw into the figures folder."""
    p = f"figures/{name}"
    return figure(
        ctx, p, f"{name} not generated yet: run the notebooks (python scripts/run_notebooks.py)"
    )


def textwrap_label(s: str, width: int = 28) -> str:
    """A label wrapped onto lines of ``width``."""
    import textwrap

    return "\n".join(textwrap.wrap(s, width))


def fig_curves(ctx: Context, runs: list[Run]) -> str | None:
    """Training curves (the rolling mean over WINDOW episodes against env frames), one panel
    per control mode, a cell's seeds as their mean with a min-max band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not runs:
        return None
    cells = group_cells(runs)
    controls = sorted({control_of(m[0]) for m in cells.values()})
    fig, axes = plt.subplots(
        1, len(controls), figsize=(5.2 * len(controls), 4.6), squeeze=False, sharey=True
    )
    for ax, ctrl in zip(axes[0], controls, strict=True):
        for cell, members in cells.items():
            if control_of(members[0]) != ctrl:
                continue
            curves = [
                (np.array([e["frames"] for e in r.episodes]), rolling(r.returns))
                for r in members
                if r.episodes
            ]
            end = min(c[0][-1] for c in curves)
            grid = np.linspace(0, end, 300)
            ys = np.array([np.interp(grid, x, y) for x, y in curves])
            label = cell.replace(f", {ctrl}", "")
            done = all(r.completed for r in members)
            label += "" if done else " (stopped early)"
            if len(members) > 1:
                label += f", {len(members)} seeds (min–max band)"
            (line,) = ax.plot(grid, ys.mean(axis=0), label=label, lw=1.2)
            if len(members) > 1:
                ax.fill_between(
                    grid, ys.min(axis=0), ys.max(axis=0), color=line.get_color(), alpha=0.2
                )
            if not done:
                ax.plot([end], [ys.mean(axis=0)[-1]], "x", color=line.get_color(), ms=7)
        ax.axhline(GOAL, color="k", ls="--", lw=0.8)
        ax.set_title(f"{ctrl} control", fontsize=9)
        ax.set_xlabel("env frames (thousands)")
        ax.xaxis.set_major_formatter(lambda x, _: f"{x / 1e3:.0f}")
        ax.grid(alpha=0.3)
        # below the panel, never over the curves
        ax.legend(fontsize=6.5, loc="upper center", bbox_to_anchor=(0.5, -0.2), frameon=False)
    axes[0][0].set_ylabel(f"training return\n({WINDOW}-episode mean)")
    return savefig(ctx, fig, "report_carracing_curves.png")


def fig_eval(ctx: Context, runs: list[Run]) -> str | None:
    """Each cell's test mean with its 95 % CI per test colour, on the larger test set where
    it has one."""
    import matplotlib.pyplot as plt

    cells = group_cells(runs)
    items = []
    for cell, members in cells.items():  # the larger test set where a cell has it (@tab:eval)
        proto = "large" if eval_groups(members, "large", "best") else "brief"
        proto_txt = "large test set" if proto == "large" else "10 scenarios"
        for kind in ("static", "randomized"):
            g = eval_groups(members, proto, "best", kind)
            if g:
                items.append((cell, proto_txt, kind, estimate(g)))
    if not items:
        return None
    labels = list(dict.fromkeys(c for c, *_ in items))
    fig, ax = plt.subplots(figsize=(7.2, 0.6 + 0.4 * len(labels)))
    style = {
        ("10 scenarios", "static"): ("o", "tab:blue", -0.15),
        ("10 scenarios", "randomized"): ("s", "tab:orange", 0.15),
        ("large test set", "static"): ("o", "tab:green", -0.15),
        ("large test set", "randomized"): ("s", "tab:red", 0.15),
    }
    seen = set()
    for cell, proto_txt, kind, (m, lo, hi) in items:
        marker, color, dy = style[(proto_txt, kind)]
        y = labels.index(cell) + dy
        lab = f"{proto_txt}, {'random' if kind == 'randomized' else 'standard'} colours"
        ax.errorbar(
            [m],
            [y],
            xerr=[[m - lo], [hi - m]],
            fmt=marker,
            color=color,
            ms=4,
            capsize=2,
            lw=1,
            label=None if lab in seen else lab,
        )
        seen.add(lab)
    ax.set_yticks(range(len(labels)), [textwrap_label(c, 46) for c in labels], fontsize=6.5)
    ax.invert_yaxis()
    ax.axvline(GOAL, color="k", ls="--", lw=0.8)
    ax.set_xlabel("test return per episode (best snapshot): mean, 95 % bootstrap CI", fontsize=8)
    ax.grid(alpha=0.3, axis="x")
    ax.legend(fontsize=6.5, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=2, frameon=False)
    return savefig(ctx, fig, "report_carracing_eval.png")


def fig_epsilon(ctx: Context, runs: list[Run]) -> str | None:
    """One line per distinct schedule (runs sharing one are named together), drawn up to the
    last logged step of the longest of those runs; dots: epsilon logged at episode ends."""
    import matplotlib.pyplot as plt

    from dqnlib.agent import linear_epsilon

    if not runs:
        return None
    sched: dict[tuple, list[Run]] = {}
    for r in runs:
        key = (
            r.dqn.get("eps_start", 1.0),
            r.dqn.get("eps_end", 0.05),
            r.dqn.get("eps_decay_steps", 0),
        )
        sched.setdefault(key, []).append(r)
    fig, ax = plt.subplots(figsize=(9.0, 2.2))
    for (s0, s1, n), members in sched.items():
        end = max(r.steps for r in members)
        xs = np.linspace(0, end, 400)
        camps: dict[str, int] = {}
        for r in members:  # a campaign's runs by count, a single run by name
            camps[r.campaign or r.name] = camps.get(r.campaign or r.name, 0) + 1
        names = ", ".join(c if c in {r.name for r in members} else
                          f"{c} ({k} run{'s' if k > 1 else ''})"
                          for c, k in camps.items())  # fmt: skip
        (line,) = ax.plot(
            xs,
            [linear_epsilon(int(x), s0, s1, n) for x in xs],
            lw=1.2,
            label=textwrap_label(f"{s0:g} → {s1:g} over {n:,} steps: {names}", 60),
        )
        r0 = members[0]
        ax.plot(
            [e["steps"] for e in r0.episodes],
            [e["epsilon"] for e in r0.episodes],
            ".",
            ms=2,
            color=line.get_color(),
        )
    ax.set_xlabel("agent step (each line ends at its runs' last logged step)")
    ax.set_ylabel("ε")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6.5, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return savefig(ctx, fig, "report_carracing_epsilon.png")


def fig_rn_network(ctx: Context, runs: list[Run]) -> str | None:
    """A diagram of each distinct vector-input network among the robot runs."""
    import matplotlib.pyplot as plt

    from dqnlib.config import DQNConfig
    from dqnlib.plots import network_diagram

    shapes = {}
    for r in runs:
        shape = tuple(r.meta.get("obs_shape") or ())
        if len(shape) == 1:
            key = (
                shape,
                r.meta.get("n_actions"),
                tuple(r.dqn.get("hidden", ())),
                bool(r.dqn.get("dueling")),
            )
            shapes.setdefault(key, []).append(r)
    if not shapes:
        return None
    # two per row (page limit): each diagram keeps its single-column scale
    cols = min(2, len(shapes))
    rows = -(-len(shapes) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6 * cols, 1.45 * rows), squeeze=False)
    for ax in axes.flat[len(shapes) :]:
        ax.set_axis_off()
    for ax, ((shape, n_act, hidden, dueling), members) in zip(
        axes.flat, shapes.items(), strict=False
    ):
        net = DQNConfig(conv=(), hidden=hidden, dueling=dueling).build_qnet(shape, n_act)
        modes = sorted({str(r.env.get("mode")) for r in members})
        network_diagram(
            net, shape, title=f"{', '.join(modes)}: input {shape[0]}, {n_act} actions", ax=ax
        )
    return savefig(ctx, fig, "report_robotnav_network.png")


def validated_campaign_root(runs: list[Run]) -> Path | None:
    """The first campaign directory (by name: part1) whose runs log validation."""
    roots = sorted({r.path.parent for r in runs if r.campaign and validation_rows(r)})
    return roots[0] if roots else None


def fig_q_estimates(ctx: Context, runs: list[Run]) -> str | None:
    """dqnlib.analysis.plot_q_estimates for the first campaign whose runs log validation."""
    from dqnlib.analysis import plot_q_estimates

    root = validated_campaign_root(runs)
    if root is None:
        return None
    names = [r.path.name for r in runs if r.path.parent == root]  # --committed: only those
    fig = plot_q_estimates(root, completed_only=True, names=names)  # none still training
    return savefig(ctx, fig, "report_carracing_q_estimates.png")


def fig_campaign_curves(ctx: Context, runs: list[Run]) -> str | None:
    """dqnlib.analysis.plot_campaign_curves (training and validation return, mean over seeds
    with a min-max band, per mode and method) for the method x mode campaign: the first
    campaign whose runs log validation, its standard-colour runs, completed ones only."""
    from dqnlib.analysis import plot_campaign_curves

    root = validated_campaign_root(runs)
    if root is None:
        return None
    fig = plot_campaign_curves(root, completed_only=True)
    fig.set_size_inches(12, 3.6)
    handles, labels = fig.axes[0].get_legend_handles_labels()
    for ax in fig.axes:  # one legend below the panels, never over the curves
        if ax.get_legend():
            ax.get_legend().remove()
        ax.set_ylabel("")
    fig.axes[0].set_ylabel("return (mean over seeds,\nband: min-max)")
    fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=7, frameon=False)
    return savefig(ctx, fig, "report_carracing_campaign_curves.png", rect=(0, 0.14, 1, 1))


def levers900_curves(runs: list[Run]) -> dict | None:
    """What fig_levers900 draws: 'recipe' (the 900 recipe's completed static seeds' validation
    means interpolated on a common grid of env frames: 'x', 'mean', 'min', 'max', 'n'; None
    without such a seed) and 'levers' (per run of the levers campaign with a validation row:
    'label', 'x', 'y', 'stopped'); None where no lever run has validated yet."""

    def curve(r: Run) -> tuple[np.ndarray, np.ndarray] | None:
        rows = validation_rows(r)
        if not rows:
            return None
        return (np.array([float(v["frames"]) for v in rows]),
                np.array([float(v["mean"]) for v in rows]))  # fmt: skip

    levers = []
    mine = (r for r in runs if r.campaign == CAMPAIGNS["levers"])
    for r in sorted(mine, key=lambda r: r.name):
        c = curve(r)
        if c is None:
            continue
        label = r.path.name.replace("-double-continuous", "")
        if not r.completed:  # a snapshot (commit_finished --snapshot-every): it trains on
            still = str(r.meta.get("stop_reason") or "").startswith("snapshot")
            label += f" ({'training' if still else 'stopped'} at {r.steps / max(r.budget, 1):.0%})"
        levers.append({"label": label, "x": c[0], "y": c[1], "stopped": not r.completed})
    if not levers:
        return None
    base = [c for r in runs if r.campaign == CAMPAIGNS["recipe"] and r.completed
            and not r.env.get("randomize") and r.path.name.startswith("double-continuous-")
            for c in [curve(r)] if c]  # fmt: skip
    recipe = None
    if base:
        grid = np.linspace(max(x[0] for x, _ in base), min(x[-1] for x, _ in base), 200)
        ys = np.array([np.interp(grid, x, y) for x, y in base])
        recipe = {"x": grid, "mean": ys.mean(axis=0), "min": ys.min(axis=0),
                  "max": ys.max(axis=0), "n": len(base)}  # fmt: skip
    return {"recipe": recipe, "levers": levers}


def fig_levers900(ctx: Context, runs: list[Run]) -> str | None:
    """The 900 recipe's levers as they learn (levers900_curves): each lever run's validation mean
    (10 tracks every 25,000 steps) against the 900 recipe's completed static seeds (their mean,
    with a min-max band), over env frames; a run stopped before its budget ends in a cross."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = levers900_curves(runs)
    if data is None:
        return None
    fig, ax = plt.subplots(figsize=(8.4, 2.9))
    rec = data["recipe"]
    if rec is not None:
        ax.plot(rec["x"], rec["mean"], color="k", lw=1.4,
                label=f"the long setup, {rec['n']} seeds (min–max band)")  # fmt: skip
        ax.fill_between(rec["x"], rec["min"], rec["max"], color="k", alpha=0.12)
    for c in data["levers"]:
        (line,) = ax.plot(c["x"], c["y"], lw=1.0, label=c["label"])
        if c["stopped"]:
            ax.plot([c["x"][-1]], [c["y"][-1]], "x", color=line.get_color(), ms=6)
    ax.set_xlabel("env frames (millions)")
    ax.xaxis.set_major_formatter(lambda v, _: f"{v / 1e6:.1f}")
    ax.set_ylabel("validation mean return", fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6.5, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return savefig(ctx, fig, "report_carracing_levers.png")


def study_figure(ctx: Context, panels, base_means: list[float]) -> str:
    """One small panel per factor: each seed's test mean per value, the baseline in black;
    a numeric factor's values in increasing order."""
    import matplotlib.pyplot as plt

    n = len(panels)
    cols = min(5, n)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(1.6 * cols + 0.4, 1.7 * rows + 0.3),
                             sharey=True, squeeze=False)  # fmt: skip
    for ax, (name, base_label, panel, base_value) in zip(axes.flat, panels, strict=False):
        entries = [(base_label, base_means, base_value, True)]
        entries += [(lab, pts, v, False) for lab, pts, v in panel]
        if base_value is not None:  # numeric: by value
            entries.sort(key=lambda e: e[2])
        labels = [e[0] for e in entries]
        for x, (_, pts, _, is_base) in enumerate(entries):
            color = "k" if is_base else "C0"
            ax.plot([x] * len(pts), pts, "o", ms=3, color=color, alpha=0.7)
            if pts:
                ax.plot([x - 0.25, x + 0.25], [np.mean(pts)] * 2, color=color, lw=1.5)
        ax.set_xticks(range(len(labels)), labels, fontsize=6, rotation=20)
        ax.set_title(name, fontsize=7)
        ax.tick_params(axis="y", labelsize=6)
        ax.grid(alpha=0.3, axis="y")
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    for ax in axes[:, 0]:
        ax.set_ylabel("test mean return", fontsize=6)
    fig.tight_layout()
    return savefig(ctx, fig, "report_study.png")
