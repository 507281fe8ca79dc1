"""The benchmark records (bench/results/): the training throughput against Stable-Baselines3
for the appendix, the README's training-speed line, and the faster kernels' share of the runs."""

from __future__ import annotations

import json

import numpy as np

from .context import Context
from .runs import Run, discover
from .text import code, fmt, load


def throughput(ctx: Context) -> dict[tuple, list[float]]:
    """(system, renderer, threads, same tracks) -> env frames/s of every training-throughput record
    in bench/results/train_throughput*.json (each a short DQN training run)."""
    out: dict[tuple, list[float]] = {}
    for f in sorted(ctx.bench.glob("train_throughput*.json")):
        data = load(f)
        recs = data.get("records", []) if isinstance(data, dict) else []
        for r in recs:
            if isinstance(r, dict) and "frames_per_s" in r and "system" in r:
                key = (
                    r["system"],
                    r.get("renderer", "?"),
                    r.get("threads"),
                    bool(r.get("same_tracks")),
                )
                out.setdefault(key, []).append(float(r["frames_per_s"]))
    return out


def bench_data(ctx: Context) -> dict:
    """The appendix's throughput table (one row per renderer and threads, the systems side by
    side) and its line of medians."""
    files = sorted(ctx.bench.glob("*.json")) if ctx.bench.is_dir() else []
    if not files:
        return {"text": "No benchmark results are committed yet.", "header": [], "rows": []}
    merged: dict[tuple, list[float]] = {}  # same tracks or not: the same work per frame
    for (system, renderer, threads, _same), v in throughput(ctx).items():
        merged.setdefault((system, renderer, threads), []).extend(v)
    systems = sorted({k[0] for k in merged})
    rows = []  # one row per (renderer, threads), the systems side by side
    for renderer, threads in sorted({k[1:] for k in merged}, key=str):
        row = [renderer, str(threads)]
        for system in systems:
            v = merged.get((system, renderer, threads))
            row += ([str(len(v)), fmt(float(np.median(v))), f"{fmt(min(v))}–{fmt(max(v))}"]
                    if v else ["–"] * 3)  # fmt: skip
        rows.append(row)
    header = ["renderer", "threads"]
    for system in systems:
        header += [f"{system}: runs", "median env frames/s", "range"]
    medians = "; ".join(  # the table's medians in one line (page limit): its rows stay in data
        f"{r[0]} renderer, {r[1]} thread{'' if r[1] == '1' else 's'}: "
        + " vs ".join(r[3 + 3 * i] for i in range(len(systems)))
        for r in rows
    )
    return {
        "header": header,
        "text": "dqnlib's throughput against Stable-Baselines3 (a 3,000-step DQN run on pixels, "
        f"the same settings, the runs' 2-core CPU), median env frames/s "
        f"({' vs '.join(systems)}): {medians} "
        f"(ranges, other tables: {code('bench/README.md')}, {len(files)} result files).",
        "rows": rows,
    }


def training_speed_line(ctx: Context) -> str:
    """One README line: the measured training speed of dqnlib on this CPU (from bench/results)."""
    t = throughput(ctx)
    v = t.get(("dqnlib", "fast", 1, True)) or t.get(("dqnlib", "fast", 1, False))
    if not v:
        return "Training speed: no throughput benchmark is committed yet."
    fps = float(np.median(v))
    per100k = 100_000 * 4 / fps / 60  # action repeat 4: 4 env frames per agent step
    return (
        f"Training speed on the 2-core CPU (median of {len(v)} benchmark runs, dqnlib, fast "
        f"renderer, 1 torch thread, `bench/results/train_throughput*.json`): {fps:.0f} env "
        f"frames/s, so about {per100k:.0f} min per 100,000 agent steps at action repeat 4."
    ) + campaign_speed_text(ctx)


def campaign_speed_text(ctx: Context) -> str:
    """The Part I campaign's own speed: env frames over training wall time of its finished
    runs (validation included, test evaluation not; a run's wall time includes any time it
    shared the CPU with another training or was paused)."""
    done = [r for r in discover(ctx, "carracing") if r.campaign == "part1" and r.completed]
    wall = sum(r.wall_s() for r in done)
    if not done or wall <= 0:
        return ""
    frames = sum(r.frames for r in done)
    return (
        f" The campaign's {len(done)} finished runs: {frames:,} env frames in "
        f"{wall / 3600:.1f} h of training, {frames / wall:.0f} env frames/s (validation "
        "included; a run's wall time includes time shared with another training or paused)."
    )


def kernels_text(ctx: Context, runs: list[Run]) -> str:
    """Which runs trained on dqnlib.kernels' faster CPU kernels (config.json 'runtime'; runs
    from before that file field used torch's stock kernels)."""
    fast = [r for r in runs if (r.meta.get("runtime") or {}).get("fast_kernels")]
    if not fast:
        return ""
    flushed = [r for r in fast if r.meta["runtime"].get("flush_denormal")]
    bench = ctx.bench / "denormal_update.json"
    ratio = (
        f" ({json.loads(bench.read_text())['summary']['update_ratio_off_over_on']:.2f}x "
        "faster on a trained state, `bench/results/denormal_update.json`)"
        if bench.exists()
        else ""
    )
    flush = (
        f" {len(flushed)} of them (at least from their last restart) also flushed denormal "
        f"floats to zero{ratio}, which leaves the weights bit for bit the same."
        if flushed
        else ""
    )
    kept = [r for r in fast if r.meta["runtime"].get("keep_freed_memory")]
    mallopt = ctx.bench / "recipe_mallopt.json"
    speed = ""
    if mallopt.exists():
        fps = json.loads(mallopt.read_text())[-1]["frames_per_s"]
        speed = (f" ({fmt(fps['small_inproc'])} env frames/s end to end against "
                 f"{fmt(fps['small_inproc_nokeep'])} without it, "
                 "`bench/results/recipe_mallopt.json`)")  # fmt: skip
    if kept:
        flush += (
            f" {len(kept)} (from their last restart) also kept freed heap memory, so the "
            f"update's temporaries stop faulting fresh pages in{speed}."
        )
    return (
        f"{len(fast)} of the {len(runs)} runs trained with `dqnlib.kernels` (the first conv "
        "layer's weight gradient computed as a dilated convolution, and fused Adam: the same "
        "maths in less time per update (bench/README.md), results that differ from torch's stock "
        "kernels by rounding as they do between CPU models); the others with torch's stock "
        "kernels (each run's `config.json`, `runtime`)." + flush
    )
