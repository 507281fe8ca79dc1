"""Markdown tables for bench/README.md from the JSON files in bench/results/.

Every number it prints is read from (or is a ratio of numbers in) those files:

    python bench/make_tables.py bench/results/train_throughput_t2.json \
        bench/results/train_throughput_t1_same_tracks.json bench/results/replay_memory.json \
        bench/results/profile_t1_400steps.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path


def _med(rs: list[dict], key: str) -> float:
    return statistics.median(r[key] for r in rs)


def train_table(path: Path | list[Path]) -> str:
    paths = path if isinstance(path, list) else [path]
    recs = [r for p in paths for r in json.loads(p.read_text())["records"]]
    path = Path(" + ".join(p.name for p in paths))
    head = recs[0]
    runs = [r for r in recs if "system" in r and "discarded" not in r]
    discarded = [r for r in recs if "discarded" in r]
    by: dict[tuple[str, str], list[dict]] = {}
    for r in runs:
        by.setdefault((r["system"], r["renderer"]), []).append(r)
    m = head["machine"]
    a = head["args"]
    lines = [
        f"**{path.name}**: {a['steps']} agent steps per run, "
        f"{a['rounds'] if len(paths) == 1 else 'pooled'} rounds, "
        f"{runs[0]['threads']} torch thread(s), {m['cpu_model']} ({m['nproc']} cores), "
        f"torch {m['torch']}, gymnasium {m['gymnasium']}, SB3 {m['stable_baselines3']}.",
        "",
        "| system | renderer | env class | runs | agent steps/s | env frames/s | updates/s "
        "| updates | peak RSS MiB | env share of time | other processes' cores during runs |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    med: dict[tuple[str, str], dict[str, float]] = {}
    for (system, renderer), rs in sorted(by.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        med[(system, renderer)] = {
            k: _med(rs, k) for k in ("steps_per_s", "frames_per_s", "updates_per_s")
        }
        med[(system, renderer)]["peak_rss_mib"] = _med(rs, "peak_rss_mib")
        ups = sorted({r["updates"] for r in rs})
        loads = ", ".join(
            "n/a" if r.get("other_cores") is None else f"{r['other_cores']:.2f}" for r in rs
        )
        env_share = _med(rs, "env_fraction")
        mm = med[(system, renderer)]
        lines.append(
            f"| {system} | {renderer} | {rs[0]['env_class']} | {len(rs)} "
            f"| {mm['steps_per_s']:.2f} | {mm['frames_per_s']:.1f} | {mm['updates_per_s']:.2f} "
            f"| {'/'.join(map(str, ups))} | {mm['peak_rss_mib']:.0f} | {env_share:.0%} | {loads} |"
        )
    lines += ["", "Medians over the runs; ratios of the medians:", ""]
    lines += ["| ratio | env frames/s | updates/s | peak RSS |", "|---|---|---|---|"]

    def ratio(num: tuple[str, str], den: tuple[str, str], label: str) -> None:
        if num in med and den in med:
            n, d = med[num], med[den]
            lines.append(
                f"| {label} | {n['frames_per_s'] / d['frames_per_s']:.3f} "
                f"| {n['updates_per_s'] / d['updates_per_s']:.3f} "
                f"| {n['peak_rss_mib'] / d['peak_rss_mib']:.3f} |"
            )

    ratio(("dqnlib", "fast"), ("sb3", "fast"), "dqnlib / SB3, both fast renderer (learner side)")
    ratio(("dqnlib", "stock"), ("sb3", "stock"), "dqnlib / SB3, both stock renderer")
    ratio(("dqnlib", "fast"), ("sb3", "stock"), "dqnlib fast / SB3 stock (out of the box)")
    ratio(("dqnlib", "fast"), ("dqnlib", "stock"), "dqnlib fast / dqnlib stock (env side)")
    ratio(("sb3", "fast"), ("sb3", "stock"), "SB3 fast / SB3 stock (env side)")
    disturbed = [r for r in runs if r.get("disturbed")]
    lines += [
        "",
        f"Runs discarded and redone because of background load: {len(discarded)}"
        + "".join(
            f"\n- {r['system']}/{r['renderer']} round {r['round']}: {r['discarded']}"
            for r in discarded
        ),
        "",
        f"Runs kept although disturbed (attempts or time used up): {len(disturbed)}"
        + "".join(
            f"\n- {r['system']}/{r['renderer']} round {r['round']}: {r['disturbed']}"
            for r in disturbed
        ),
    ]

    def fr(system: str, renderer: str) -> float | None:
        return med.get((system, renderer), {}).get("frames_per_s")

    goals = ["", "Goals (env frames/s, ratio of medians):", ""]
    df, sf, ds, ss = (
        fr("dqnlib", "fast"),
        fr("sb3", "fast"),
        fr("dqnlib", "stock"),
        fr("sb3", "stock"),
    )
    if df and ss:
        v = df / ss
        goals.append(
            f"- (a) dqnlib default renderer vs SB3 on Gymnasium's stock CarRacing: {v:.2f}x "
            f"-> {'met' if v >= 2 else 'missed'} (goal >= 2x)"
        )
    if df and sf:
        v = df / sf
        goals.append(
            f"- (a') dqnlib vs SB3, both on the fast renderer (learner side only): {v:.2f}x "
            f"-> {'met' if v >= 2 else 'missed'} (goal >= 2x)"
        )
    if ds and ss:
        v = ds / ss
        goals.append(
            f"- (b) dqnlib vs SB3, both on the stock renderer: {v:.3f}x "
            f"-> {'met' if v >= 1 else 'missed'} (goal >= 1, i.e. not slower)"
        )
    lines += goals
    others = sorted({o for r in runs for o in r.get("other_training", [])})
    busy = sorted({b.split(" ", 2)[2] for r in runs for b in r.get("busy_processes_after", [])})
    lines += [
        "",
        f"`dqnlib train` processes seen during the runs: {len(others)}"
        + ("".join(f"\n- `{o}`" for o in others) if others else "."),
        "",
        "Other processes with >= 10 % CPU averaged over their lifetime (paused ones included), "
        "seen after the runs: "
        + (f"{len(busy)}" + "".join(f"\n- `{b}`" for b in busy) if busy else "none."),
    ]
    return "\n".join(lines)


def replay_table(path: Path) -> str:
    data = json.loads(path.read_text())
    summ = [r for r in data["records"] if "summary" in r]
    rows = {(r["capacity"], r["buffer"]): r for r in data["records"] if "buffer" in r}
    lines = [
        f"**{path.name}** (bytes from the arrays' `nbytes`; obs 4x84x84 uint8):",
        "",
        "| capacity | dqnlib FrameReplayBuffer | SB3 ReplayBuffer | SB3 optimize_memory_usage "
        "| dqnlib / SB3 | dqnlib / SB3-optimized | <= 1/4? |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in summ:
        cap = s["capacity"]
        b = {k[1]: v for k, v in rows.items() if k[0] == cap}
        ours = b["dqnlib.FrameReplayBuffer"]
        plain = b["sb3.ReplayBuffer(optimize_memory_usage=False)"]
        opt = b["sb3.ReplayBuffer(optimize_memory_usage=True)"]

        def cell(r: dict) -> str:
            return f"{r['nbytes']:,} B ({r['gib']:.3f} GiB, {r['bytes_per_transition']:,} B/t)"

        lines.append(
            f"| {cap:,} | {cell(ours)} | {cell(plain)} | {cell(opt)} "
            f"| {s['ratio_vs_sb3']:.4f} | {s['ratio_vs_sb3_optimized']:.4f} "
            f"| {'yes' if s['goal_at_most_quarter_of_optimized'] else 'no'} |"
        )
    return "\n".join(lines)


def profile_table(path: Path) -> str:
    data = json.loads(path.read_text())
    recs = data["records"]
    cols = [f"{r['system']} {r['renderer']}" for r in recs]
    groups: list[str] = []
    for r in recs:
        groups += [g for g in r["profile"]["groups_s"] if g not in groups]
    lines = [
        f"**{path.name}**: cProfile own time (s) per group; {recs[0]['steps']} agent steps, "
        f"{recs[0]['updates']} updates, {recs[0]['threads']} thread; `{data['command']}`",
        "",
        "| group | " + " | ".join(cols) + " |",
        "|---|" + "---|" * len(cols),
    ]
    for g in groups:
        cells = [f"{r['profile']['groups_s'].get(g, 0.0):.2f}" for r in recs]
        lines.append(f"| {g} | " + " | ".join(cells) + " |")

    def part(prefix: str) -> list[str]:
        return [
            f"{sum(v for k, v in r['profile']['groups_s'].items() if k.startswith(prefix)):.2f}"
            for r in recs
        ]

    lines.append("| **all env** | " + " | ".join(part("env:")) + " |")
    lines.append("| **all torch** | " + " | ".join(part("torch:")) + " |")
    lines.append(
        "| **profiled total** | "
        + " | ".join(f"{r['profile']['total_s']:.2f}" for r in recs)
        + " |"
    )
    lines.append(
        "| wall clock of the run | " + " | ".join(f"{r['seconds']:.2f}" for r in recs) + " |"
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", type=Path, nargs="+", help="JSON files written with --out")
    parser.add_argument(
        "--pool", action="store_true", help="also one table of all train_throughput files' runs"
    )
    args = parser.parse_args(argv)
    if args.pool:
        train = [
            f for f in args.files if json.loads(f.read_text()).get("bench") == "train_throughput"
        ]
        print("Pooled over " + ", ".join(f.name for f in train) + ":\n")
        print(train_table(train))
        print()
        return 0
    for f in args.files:
        bench = json.loads(f.read_text()).get("bench")
        if bench == "train_throughput":
            print(train_table(f))
        elif bench == "train_throughput_profile":
            print(profile_table(f))
        else:
            print(replay_table(f))
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
