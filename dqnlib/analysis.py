"""Campaign statistics: per method x mode, the mean and IQM of test returns with bootstrap CIs.

Following Agarwal et al. (2021, "Deep RL at the edge of the statistical precipice"): with few
seeds, report the interquartile mean (IQM) besides the mean, and a stratified bootstrap CI that
resamples seeds and, within each seed, its test tracks.

>>> iqm([0, 1, 2, 3, 4, 5, 6, 7])
3.5
"""

from __future__ import annotations

import csv
import json
import math
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .naming import seed_group


def iqm(values: Sequence[float]) -> float:
    """Interquartile mean: the mean of the middle 50% (the 25%-75% trimmed mean)."""
    x = np.sort(np.asarray(values, dtype=float).ravel())
    n = len(x)
    if n == 0:
        return float("nan")
    lo, hi = int(np.floor(0.25 * n)), int(np.ceil(0.75 * n))
    return float(x[lo:hi].mean()) if hi > lo else float(x.mean())


N_BOOT = 4000  # bootstrap draws: the 2.5 % point moves by ~0.3 return between seeds of the draws


def _groups(per_seed: Sequence[Sequence[float]]) -> list[np.ndarray]:
    """The non-empty seeds' returns as float64 arrays, in a canonical order: every statistic
    here is symmetric in the seeds, so the draws need not depend on their order."""
    gs = (np.asarray(g, dtype=float).ravel() for g in per_seed if len(g))
    return sorted(gs, key=lambda g: (len(g), g.tobytes()))


def rng_for(groups: Sequence[np.ndarray], salt: str = "") -> np.random.Generator:
    """A bootstrap RNG seeded by the data it resamples (and ``salt``): the same returns get
    the same draws, so one set of runs has one interval wherever it is quoted (notebook,
    README, report, the goal's verdict), and adding a run never changes another run's."""
    crc = zlib.crc32(salt.encode())
    for g in groups:
        crc = zlib.crc32(np.asarray(g, dtype=float).tobytes(), zlib.crc32(b"|", crc))
    return np.random.default_rng(crc)


def boot_means(
    per_seed: Sequence[Sequence[float]], salt: str = "", n_boot: int = N_BOOT
) -> np.ndarray:
    """Bootstrap distribution of the mean over seeds of each seed's mean over episodes.

    Two levels: seeds are resampled (when there are several), then episodes within each seed.
    The draws follow the data (rng_for); ``salt`` makes two samples of a difference
    independent even where their values coincide.

    >>> d = boot_means([[1.0, 1.0, 1.0]], n_boot=50)
    >>> float(d.min()), float(d.max())
    (1.0, 1.0)
    """
    groups = _groups(per_seed)
    if not groups:
        return np.full(n_boot, np.nan)
    rng = rng_for(groups, salt)
    k = len(groups)
    means = np.stack(
        [g[rng.integers(len(g), size=(n_boot, len(g)))].mean(axis=1) for g in groups], axis=1
    )  # (n_boot, k): a resample of every seed's episodes per draw
    if k == 1:
        return means[:, 0]
    picks = rng.integers(k, size=(n_boot, k))  # resampled seeds
    return means[np.arange(n_boot)[:, None], picks].mean(axis=1)


def seed_mean(per_seed: Sequence[Sequence[float]]) -> float:
    """The mean over seeds of each seed's mean return: the centre of ``bootstrap_ci``'s
    interval (the pooled mean would weigh a seed by its track count).

    >>> seed_mean([[1.0, 1.0, 1.0, 1.0], [3.0]])
    2.0
    """
    groups = _groups(per_seed)
    return float(np.mean([g.mean() for g in groups])) if groups else float("nan")


def estimate(per_seed: Sequence[Sequence[float]]) -> tuple[float, float, float]:
    """(mean over seeds of the per-seed means, 95 % bootstrap CI low, high); the same
    returns give the same interval wherever they are quoted."""
    groups = _groups(per_seed)
    if not groups:
        return (float("nan"),) * 3
    lo, hi = np.percentile(boot_means(groups), [2.5, 97.5])
    return seed_mean(groups), float(lo), float(hi)


def bootstrap_ci(
    per_seed: Sequence[Sequence[float]],
    stat=np.mean,
    reps: int = N_BOOT,
    level: float = 0.95,
    seed: int | None = None,
) -> tuple[float, float]:
    """Two-level bootstrap CI of ``stat``: resample seeds, then each chosen seed's tracks.
    With one seed it is the CI over that seed's tracks only (say n!).

    By default the draws follow the data (rng_for), and ``stat=np.mean`` is the mean over
    seeds of the per-seed means (boot_means: the same as the mean over all returns when the
    seeds have as many tracks each), so this is the interval that ``estimate`` and the report
    give for the same returns. Any other ``stat`` (e.g. ``iqm``) is taken over the pooled
    resampled returns. An int ``seed`` draws from it instead, over the pooled returns for
    every ``stat`` (experiments/action_set_pilot.py's committed intervals use seed 0)."""
    groups = _groups(per_seed) if seed is None else [
        np.asarray(g, dtype=float) for g in per_seed if len(g)]  # fmt: skip
    if not groups:
        return float("nan"), float("nan")
    a = (1 - level) / 2
    if seed is None and stat is np.mean:
        d = boot_means(groups, n_boot=reps)
        return float(np.quantile(d, a)), float(np.quantile(d, 1 - a))
    rng = np.random.default_rng(seed) if seed is not None else rng_for(groups, "stat")
    out = np.empty(reps)
    for i in range(reps):
        pick = rng.integers(len(groups), size=len(groups))
        sample = [groups[j][rng.integers(len(groups[j]), size=len(groups[j]))] for j in pick]
        out[i] = stat(np.concatenate(sample))
    return float(np.quantile(out, a)), float(np.quantile(out, 1 - a))


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval (95 % by default) of a proportion ``k / n``.

    >>> [round(v, 4) for v in wilson(495, 500)]
    [0.9768, 0.9957]
    >>> wilson(0, 0)
    (0.0, 1.0)
    """
    if n <= 0:
        return (0.0, 1.0)
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def inexact_resumes(meta: dict[str, Any]) -> list[dict[str, Any]]:
    """The entries of a run's config.json ``resumes`` that did not continue it exactly: its
    replay refilled (e.g. a fresh clone without the checkpoint) or a restart from step 0."""
    return [r for r in meta.get("resumes") or []
            if isinstance(r, dict) and r.get("replay") in ("refilled", "restart")]  # fmt: skip


def campaign_runs(root: str | Path) -> list[dict[str, Any]]:
    """Every run dir under a campaign root with its config, state and test evaluations;
    ``inexact_resumes``: the steps where config.json's ``resumes`` say the run did not go on
    exactly (its replay refilled, or a restart from step 0)."""
    from .config import DQNConfig, method_name

    root = Path(root)
    runs = []
    for d in sorted(p for p in root.iterdir() if (p / "config.json").exists()):
        meta = _read_json(d / "config.json") or {}
        dqn = meta.get("dqn", {})
        try:
            method = method_name(DQNConfig.from_dict(dqn))
        except (TypeError, ValueError):
            method = "?"
        env = meta.get("env", {})
        mode = "continuous" if env.get("continuous") else "discrete"
        runs.append({
            "name": d.name, "dir": d, "method": method, "mode": mode, "seed": meta.get("seed"),
            "randomize": bool(env.get("randomize", False)),
            "completed": bool(meta.get("completed")), "steps_done": meta.get("steps_done"),
            "total_steps": meta.get("total_steps"), "frames_done": meta.get("frames_done"),
            "inexact_resumes": [int(x.get("step", 0)) for x in inexact_resumes(meta)],
            "eval10": _read_json(d / "eval.json"), "eval100": _read_json(d / "eval_100.json"),
            "evals": {p.name: _read_json(p) for p in sorted(d.glob("eval*.json"))},
        })  # fmt: skip
    return runs


def cell_table(runs: list[dict[str, Any]], key: str = "eval100") -> list[dict[str, Any]]:
    """One row per (method, mode, randomize): seeds done, mean, IQM and 95% CIs of the test
    returns (``key``: 'eval100' for the 50 + 50 tracks, 'eval10' for the brief's 5 + 5, or
    an evaluation file's name),
    static and random colours separately too. Only completed runs count; the row says how
    many runs were left out as unfinished."""
    if key.endswith(".json"):  # an evaluation file by name, e.g. eval_2.json
        runs = [{**r, key: r.get("evals", {}).get(key)} for r in runs]
    cells: dict[tuple, dict[str, Any]] = {}
    for r in runs:
        c = cells.setdefault(
            (r["method"], r["mode"], r["randomize"]), {"done": [], "unfinished": 0}
        )
        if r["completed"] and r.get(key):
            c["done"].append(r)
        else:
            c["unfinished"] += 1
    rows = []
    for (method, mode, rand), c in sorted(cells.items()):
        per_seed = [r[key]["returns"] for r in c["done"]]
        row = {"method": method, "mode": mode, "randomize": rand, "seeds": len(per_seed),
               "unfinished": c["unfinished"]}  # fmt: skip
        for kind in ("all", "static", "randomized"):
            groups = per_seed if kind == "all" else [r[key][kind]["returns"] for r in c["done"]]
            flat = [x for g in groups for x in g]
            row[kind] = {
                "n": len(flat),
                "mean": seed_mean(groups),
                "mean_ci": bootstrap_ci(groups),
                "iqm": iqm(flat),
                "iqm_ci": bootstrap_ci(groups, stat=iqm),
            }
        rows.append(row)
    return rows


def read_csv(path: str | Path) -> list[dict[str, float]]:
    """A CSV log (episodes.csv, validation.csv) as rows of floats."""
    with open(path, newline="") as f:
        return [{k: float(v) if v not in ("", None) else float("nan") for k, v in row.items()}
                for row in csv.DictReader(f)]  # fmt: skip


def seed_band(curves: list[tuple[np.ndarray, np.ndarray]], grid: np.ndarray):
    """Mean, min and max over seeds of curves (x, y) interpolated on ``grid`` (within each
    curve's own x range; NaN outside)."""
    ys = []
    for x, y in curves:
        yi = np.interp(grid, x, y, left=np.nan, right=np.nan)
        ys.append(yi)
    Y = np.vstack(ys)
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.nanmean(Y, 0), np.nanmin(Y, 0), np.nanmax(Y, 0)


METHOD_ORDER = ("dqn", "double", "dueling", "double_dueling")


def _curves(runs, file: str, x: str, y: str, smooth: int = 1):
    out = []
    for r in runs:
        path = Path(r["dir"]) / file
        if not path.exists():
            continue
        rows = read_csv(path)
        if not rows:
            continue
        xs = np.array([row[x] for row in rows])
        ys = np.array([row[y] for row in rows])
        if smooth > 1 and len(ys) >= 1:
            from .runs import rolling_mean

            ys = rolling_mean(ys, smooth)
        out.append((xs, ys))
    return out


def plot_campaign_curves(
    root: str | Path, randomize: bool = False, goal: float = 200.0, completed_only: bool = False
):
    """Learning curves, one panel per mode, one colour per method: the mean over seeds with a
    min-max band, of the training return (rolling 20) and of the validation return (dashed).
    Unfinished runs are drawn too, to where they stopped (unless ``completed_only``); the
    legend gives seeds done/total."""
    import matplotlib.pyplot as plt

    runs = [r for r in campaign_runs(root) if r["randomize"] == randomize]
    if completed_only:
        runs = [r for r in runs if r["completed"]]
    modes = sorted({r["mode"] for r in runs})
    fig, axes = plt.subplots(1, max(len(modes), 1), figsize=(6 * max(len(modes), 1), 4),
                             squeeze=False, sharey=True)  # fmt: skip
    for ax, mode in zip(axes[0], modes, strict=False):
        for i, method in enumerate(METHOD_ORDER):
            sel = [r for r in runs if r["mode"] == mode and r["method"] == method]
            if not sel:
                continue
            color = f"C{i}"
            done = f"{sum(r['completed'] for r in sel)}/{len(sel)} done"
            for file, x, y, smooth, style, label in (
                ("episodes.csv", "frames", "return", 20, "-", f"{method} train ({done})"),
                ("validation.csv", "frames", "mean", 1, "--", f"{method} validation"),
            ):  # fmt: skip
                curves = _curves(sel, file, x, y, smooth)
                if not curves:
                    continue
                grid = np.linspace(0, max(c[0].max() for c in curves), 200)
                mean, lo, hi = seed_band(curves, grid)
                ax.plot(grid, mean, style, color=color, label=label, lw=1.5)
                if len(curves) > 1:
                    ax.fill_between(grid, lo, hi, color=color, alpha=0.15, lw=0)
        ax.axhline(goal, color="k", lw=0.8, ls=":", label=f"{goal:.0f} (the brief's bar)")
        ax.set_title(f"{mode} mode" + (", random colours" if randomize else ""))
        ax.set_xlabel("env frames")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("return (mean over seeds, band: min-max)")
    axes[0][-1].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return fig


def plot_q_estimates(
    root: str | Path,
    randomize: bool = False,
    completed_only: bool = False,
    names: Sequence[str] | None = None,
):
    """Over- and underestimation: the online net's max_a Q(s0, a) at the validation episodes'
    starts (solid) against the discounted return the greedy policy then obtained (dashed), per
    method, mean over seeds. DQN's overestimation shows as solid far above dashed. ``names``:
    only these run dirs (e.g. the committed ones)."""
    import matplotlib.pyplot as plt

    runs = [r for r in campaign_runs(root) if r["randomize"] == randomize]
    if completed_only:
        runs = [r for r in runs if r["completed"]]
    if names is not None:
        runs = [r for r in runs if r["name"] in set(names)]
    modes = sorted({r["mode"] for r in runs})
    fig, axes = plt.subplots(1, max(len(modes), 1), figsize=(6 * max(len(modes), 1), 4),
                             squeeze=False)  # fmt: skip
    for ax, mode in zip(axes[0], modes, strict=False):
        for i, method in enumerate(METHOD_ORDER):
            sel = [r for r in runs if r["mode"] == mode and r["method"] == method]
            for y, style, what in (("q_start", "-", "predicted Q(s0)"),
                                   ("g_start", "--", "discounted return")):  # fmt: skip
                curves = _curves(sel, "validation.csv", "frames", y)
                if not curves:
                    continue
                grid = np.linspace(0, max(c[0].max() for c in curves), 100)
                mean, _, _ = seed_band(curves, grid)
                ax.plot(grid, mean, style, color=f"C{i}", label=f"{method}: {what}")
        ax.set_title(f"{mode} mode: Q estimates vs returns obtained")
        ax.set_xlabel("env frames")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------- studies
def curve_auc(x: Sequence[float], y: Sequence[float], x_max: float | None = None) -> float:
    """Area under a learning curve per unit of x: the trapezoid integral of ``y`` from the first
    to the last point (those at ``x <= x_max``), divided by that span, so it is the curve's
    average height, in return units, comparable across runs of one budget. One point: its y;
    none: NaN.

    >>> curve_auc([10, 20, 40], [0, 10, 10])  # (10 * 5 + 20 * 10) / 30
    8.333333333333334
    >>> curve_auc([10, 20, 40], [0, 10, 10], x_max=20)
    5.0
    """
    xs, ys = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x_max is not None:
        keep = xs <= x_max
        xs, ys = xs[keep], ys[keep]
    if len(xs) == 0:
        return float("nan")
    if len(xs) == 1 or xs[-1] == xs[0]:
        return float(ys.mean())
    area = float(np.sum((xs[1:] - xs[:-1]) * (ys[1:] + ys[:-1]) / 2))
    return area / float(xs[-1] - xs[0])


def _curve_auc_file(path: Path, y: str, x_max: int) -> float:
    if not path.exists():
        return float("nan")
    rows = read_csv(path)
    return curve_auc([r["steps"] for r in rows], [r[y] for r in rows], x_max)


def study_runs(campaign, eval_name: str | None = None) -> list[dict[str, Any]]:
    """Every run of a study (a :class:`dqnlib.campaign.Campaign` with ``[[vary]]`` factors),
    the baseline's included wherever its dir is: factor ('baseline' for the main runs), value
    label, seed, completed, test returns (``eval_name``, default the largest test set of the
    spec, e.g. eval_100.json) and the areas under its validation and training curves
    (:func:`curve_auc` over agent steps, up to the run's budget).

    A baseline reused from another campaign (``baseline = "part1"``) brings that campaign's
    further finished seeds of the same cell too (``extra_seed``: True): runs it trained anyway,
    whose config.json matches the listed baseline run's settings with their own seed (the
    campaign runner's own check of a reused baseline)."""
    from dataclasses import replace

    from .campaign import _meta_differences, eval_file

    eval_name = eval_name or eval_file(max(campaign.test_per_kind))
    factors = {f.name for f in campaign.factors}
    out = []

    def add(name, d, r, seed, extra=False):
        meta = _read_json(d / "config.json") or {}
        ev = _read_json(d / eval_name)
        done = bool(meta.get("completed")) and (meta.get("steps_done") or 0) >= r.steps
        if extra and not (done and ev is not None):
            return  # another campaign's seed: counted once it is finished and evaluated
        out.append({
            "name": name, "dir": d, "factor": r.factor or "baseline",
            "label": r.label or "baseline", "seed": seed, "steps": r.steps,
            "completed": done and ev is not None,
            "returns": list(ev["returns"]) if ev else [],
            "val_auc": _curve_auc_file(d / "validation.csv", "mean", r.steps),
            "train_auc": _curve_auc_file(d / "episodes.csv", "return", r.steps),
            **({"extra_seed": True} if extra else {}),
        })  # fmt: skip

    for r in campaign.runs:
        if r.group != "main" and r.factor not in factors:
            continue  # an [[extra]] run: not part of the one-factor-at-a-time design
        add(r.name, campaign.run_dir(r), r, r.seed)
    seen = {r.name for r in campaign.runs}
    for r in campaign.runs:
        if r.group != "main" or r.root is None:
            continue
        prefix = seed_group(r.name)[0]
        for d in sorted(Path(r.root).glob(f"{prefix}-s*")):
            seed = d.name.removeprefix(f"{prefix}-s")
            meta = _read_json(d / "config.json")
            if d.name in seen or not seed.isdigit() or meta is None:
                continue
            twin = replace(r, name=d.name, seed=int(seed), dqn={**r.dqn, "seed": int(seed)})
            if not _meta_differences(twin, meta):
                seen.add(d.name)
                add(d.name, d, r, int(seed), extra=True)
    return out


def _setting_row(sel: list[dict[str, Any]]) -> dict[str, Any]:
    done = [r for r in sel if r["completed"]]
    per_seed = [r["returns"] for r in done]
    flat = [x for g in per_seed for x in g]

    def mean(key: str) -> float:
        v = [r[key] for r in done if r[key] == r[key]]
        return float(np.mean(v)) if v else float("nan")

    return {
        "seeds": len(done),
        "unfinished": len(sel) - len(done),
        "n": len(flat),
        "mean": seed_mean(per_seed),
        "mean_ci": bootstrap_ci(per_seed),
        "seed_means": [float(np.mean(g)) if len(g) else float("nan") for g in per_seed],
        "val_auc": mean("val_auc"),
        "val_auc_seeds": [r["val_auc"] for r in done],
        "train_auc": mean("train_auc"),
        "train_auc_seeds": [r["train_auc"] for r in done],
    }


def study_table(campaign, runs: list[dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """One row per factor value, the factor's baseline value first (the baseline's runs,
    ``is_baseline``), then the study's values in spec order: seeds done, the mean test return
    with its two-level bootstrap 95% CI (seeds, then tracks), the per-seed means, and the mean
    (and per-seed) areas under the validation and training curves. Only completed, evaluated
    runs count; ``unfinished`` says how many were left out."""
    runs = study_runs(campaign) if runs is None else runs
    base = _setting_row([r for r in runs if r["factor"] == "baseline"])
    rows = []
    for f in campaign.factors:
        rows.append({"factor": f.name, "value": f.baseline_label, "is_baseline": True,
                     "setting": f.baseline_setting, **base})  # fmt: skip
        for label, setting in zip(f.labels, f.settings, strict=True):
            sel = [r for r in runs if r["factor"] == f.name and r["label"] == label]
            rows.append({"factor": f.name, "value": label, "is_baseline": False,
                         "setting": setting, **_setting_row(sel)})  # fmt: skip
    return rows


def format_study_table(rows: list[dict[str, Any]]) -> str:
    """The study table as Markdown (the notebook's and README's view of it)."""
    lines = ["| factor | value | seeds | test return (95% CI) | validation AUC | training AUC |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        lo, hi = r["mean_ci"]
        value = f"**{r['value']}** (baseline)" if r["is_baseline"] else r["value"]
        seeds = f"{r['seeds']}" + (f" (+{r['unfinished']} unfinished)" if r["unfinished"] else "")
        lines.append(f"| {r['factor']} | {value} | {seeds} | {r['mean']:.1f} [{lo:.1f}, {hi:.1f}] "
                     f"| {r['val_auc']:.1f} | {r['train_auc']:.1f} |")  # fmt: skip
    return "\n".join(lines)


def _factor_order(factor, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """A factor's rows on its x axis: by value when numeric, else baseline first."""
    mine = [r for r in rows if r["factor"] == factor.name]
    if factor.numeric():
        return sorted(mine, key=lambda r: next(iter(r["setting"].values())))
    return mine


def plot_factor(campaign, factor: str, rows: list[dict[str, Any]] | None = None):
    """One factor of a study: the final test return (left) and the area under the validation
    curve (right) against the factor's values, each seed a point, the mean over seeds a bar
    (with the test return's 95% CI), the baseline's value in black."""
    import matplotlib.pyplot as plt

    f = next((x for x in campaign.factors if x.name == factor), None)
    if f is None:
        names = [x.name for x in campaign.factors]
        raise ValueError(f"unknown factor {factor!r}; the study has {names}")
    rows = study_table(campaign) if rows is None else rows
    mine = _factor_order(f, rows)
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
    xs = np.arange(len(mine))
    for ax, seeds_key, mean_key, ylabel in (
        (axes[0], "seed_means", "mean", "test return"),
        (axes[1], "val_auc_seeds", "val_auc", "area under validation curve"),
    ):  # fmt: skip
        for x, r in zip(xs, mine, strict=True):
            color = "k" if r["is_baseline"] else "C0"
            pts = r[seeds_key]
            offs = np.linspace(-0.08, 0.08, len(pts)) if len(pts) > 1 else np.zeros(len(pts))
            ax.plot(x + offs, pts, "o", color=color, alpha=0.6, ms=5,
                    label="seed" if x == 0 else None)  # fmt: skip
            if r[mean_key] == r[mean_key]:
                yerr = None
                if mean_key == "mean":
                    lo, hi = r["mean_ci"]
                    yerr = [[r["mean"] - lo], [hi - r["mean"]]]
                ax.errorbar(x, r[mean_key], yerr=yerr, fmt="_", color=color, ms=18, mew=2,
                            capsize=4, label="mean over seeds" if x == 0 else None)  # fmt: skip
        ax.set_xticks(xs, [f"{r['value']}\n(baseline)" if r["is_baseline"] else r["value"]
                           for r in mine], fontsize=8)  # fmt: skip
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, axis="y")
    keys = ", ".join(f.baseline_setting)
    axes[0].set_title(f"{f.name} ({keys}): test return", fontsize=9)
    axes[1].set_title(f"{f.name}: learning speed", fontsize=9)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def plot_study(campaign, out_dir: str | Path, prefix: str = "study_") -> list[Path]:
    """One figure per factor (:func:`plot_factor`) as ``<out_dir>/<prefix><factor>.png``."""
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = study_table(campaign)
    paths = []
    for f in campaign.factors:
        fig = plot_factor(campaign, f.name, rows)
        path = out_dir / f"{prefix}{f.name}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)
    return paths
