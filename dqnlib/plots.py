"""Figures drawn from run directories: learning curves and evaluation bars.

Uses matplotlib's non-interactive Agg backend when no backend was chosen, so it works headless.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

if matplotlib.get_backend().lower() not in ("agg",) and not matplotlib.is_interactive():
    try:  # notebooks keep their inline backend; scripts and CI get Agg
        import IPython

        if IPython.get_ipython() is None:
            matplotlib.use("Agg")
    except ImportError:
        matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .runs import load_json, read_episodes, rolling_mean  # noqa: E402


def learning_curves(
    runs: Mapping[str, str | Path],
    window: int = 20,
    x: str = "frames",
    goal: float | None = 200.0,
    ax: plt.Axes | None = None,
    raw: bool = True,
) -> plt.Axes:
    """Return per episode (faint) and its ``window``-episode rolling mean, for each labelled run.

    Args:
        runs: label -> run directory (each with episodes.csv).
        window: rolling-mean window (the brief's 20).
        x: 'frames', 'steps' or 'episode' on the x axis.
        goal: draw a horizontal line here (the brief's 200), or None.
        ax: axes to draw into (a new figure if None).
        raw: also draw the per-episode returns.
    """
    labels = {"frames": "env frames", "steps": "agent steps", "episode": "episode"}
    if x not in labels:
        raise ValueError(f"x={x!r}: expected one of {', '.join(map(repr, labels))}")
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    for label, run in runs.items():
        eps = read_episodes(run)
        if not eps:
            continue
        missing = [c for c in (x, "return") if c not in eps[0]]
        if missing:
            raise ValueError(
                f"{run}: episodes.csv has no {' or '.join(map(repr, missing))} column (it has "
                f"{', '.join(eps[0]) or 'none'}); plot another x (frames, steps, episode)"
            )
        xs = np.array([e[x] for e in eps])
        ys = np.array([e["return"] for e in eps])
        (line,) = ax.plot(xs, rolling_mean(ys, window), label=f"{label} ({window}-ep mean)")
        if raw:
            ax.plot(xs, ys, color=line.get_color(), alpha=0.2, linewidth=0.8)
    if goal is not None:
        ax.axhline(goal, color="k", linestyle="--", linewidth=1, label=f"goal {goal:g}")
    ax.set_xlabel(labels[x])
    ax.set_ylabel("training episode return")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def eval_bars(
    evals: Mapping[str, str | Path | dict],
    kinds: Sequence[str] = ("static", "randomized"),
    ax: plt.Axes | None = None,
) -> plt.Axes:
    """Per-scenario returns of each run's ``eval.json`` (CarRacing protocol), grouped by kind."""
    if ax is None:
        _, ax = plt.subplots(figsize=(8, 3.5))
    labels = list(evals)
    width = 0.8 / max(1, len(labels))
    for i, label in enumerate(labels):
        ev = evals[label]
        ev = (
            ev
            if isinstance(ev, dict)
            else load_json(Path(ev) / "eval.json" if Path(ev).is_dir() else ev)
        )
        rets = [r for k in kinds for r in ev[k]["returns"]]
        pos = np.arange(len(rets)) + i * width
        ax.bar(pos, rets, width=width, label=f"{label} (mean {np.mean(rets):.0f})")
    n = len(rets)
    ticks = [f"{k[0].upper()}{j + 1}" for k in kinds for j in range(n // len(kinds))]
    ax.set_xticks(np.arange(n) + 0.4 - width / 2, ticks)
    ax.set_ylabel("episode return")
    ax.set_xlabel("scenario (S = static colours, R = random colours)")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    return ax


def save(fig_or_ax, path: str | Path, dpi: int = 120) -> Path:
    """Save a figure (or an axes' figure) to ``path``, creating the folder."""
    fig = (
        fig_or_ax.figure
        if hasattr(fig_or_ax, "figure") and not hasattr(fig_or_ax, "savefig")
        else fig_or_ax
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    return path


def network_diagram(
    net, obs_shape: Sequence[int], title: str = "", ax: plt.Axes | None = None
) -> plt.Axes:
    """A block diagram of a Q-net: one box per layer with its output shape, left to right.

    Conv and linear layers are boxes (height grows with the layer's width); ReLU and Flatten are
    folded into the arrows. A dueling head is drawn as two branches (V and A) that join in eq. 7.
    """
    from torch import nn

    from .networks import DuelingHead, layer_table

    rows = layer_table(net, obs_shape)
    modules = dict(net.named_modules())
    dueling = any(isinstance(m, DuelingHead) for m in net.modules())
    if ax is None:
        _, ax = plt.subplots(figsize=(10, 3.2))
    ax.set_axis_off()

    def box(x, y, w, h, text, color):
        ax.add_patch(plt.Rectangle((x, y - h / 2), w, h, facecolor=color, edgecolor="k", lw=0.8))
        ax.text(x + w / 2, y, text, ha="center", va="center", fontsize=7)

    def arrow(x0, y0, x1, y1):
        ax.annotate("", (x1, y1), (x0, y0), arrowprops={"arrowstyle": "->", "lw": 0.8})

    x = 0.0
    box(x, 0, 1.0, 1.6, "input\n" + "x".join(map(str, obs_shape)), "#dddddd")
    x += 1.0
    # isinstance, not the type's name: dqnlib.kernels.StridedConv2d is a Conv2d too
    trunk = [r for r in rows if isinstance(modules[r["layer"]], nn.Conv2d)]
    head = [r for r in rows if isinstance(modules[r["layer"]], nn.Linear)]
    for r in trunk:
        arrow(x, 0, x + 0.3, 0)
        x += 0.3
        conv = modules[r["layer"]]
        (k, _), (st, _) = conv.kernel_size, conv.stride
        c, h, w = r["output"][1:]
        text = f"conv {c}, {k}x{k}/{st}\n-> {c}x{h}x{w}\n{r['params']:,} p"
        box(x, 0, 1.1, 1.2, text, "#9ecae1")
        x += 1.1
    if dueling:
        v_rows = [r for r in head if ".value." in r["layer"]]
        a_rows = [r for r in head if ".advantage." in r["layer"]]
        x_split = x
        for y, branch, name, color in (
            (0.9, v_rows, "V", "#a1d99b"),
            (-0.9, a_rows, "A", "#fdae6b"),
        ):
            xb = x_split
            for i, r in enumerate(branch):
                arrow(xb, 0 if i == 0 else y, xb + 0.3, y)
                xb += 0.3
                label = (
                    f"{name}: fc {r['output'][1]}"
                    if i == len(branch) - 1
                    else f"fc {r['output'][1]}"
                )
                box(xb, y, 1.0, 0.6, f"{label}\n{r['params']:,} p", color)
                xb += 1.0
        x = xb
        arrow(x, 0.9, x + 0.4, 0.1)
        arrow(x, -0.9, x + 0.4, -0.1)
        x += 0.4
        box(x, 0, 1.3, 0.8, "Q = V + A\n- mean_a A  (eq. 7)", "#fcbba1")
        x += 1.3
    else:
        for r in head:
            arrow(x, 0, x + 0.3, 0)
            x += 0.3
            box(x, 0, 1.0, 0.9, f"fc {r['output'][1]}\n{r['params']:,} p", "#a1d99b")
            x += 1.0
    total = sum(r["params"] for r in rows)
    ax.set_xlim(-0.2, x + 0.2)
    ax.set_ylim(-1.5, 1.5)
    ax.set_title(f"{title}  ({total:,} parameters)".strip(), fontsize=9)
    return ax
