"""The throughput section of bench/README.md, generated from the JSON in bench/results/.

Reads ``env_speed.jsonl`` (bench/env_speed.py's output lines), ``learner_update.json``,
``denormal_update.json``, ``recipe_kernels.json``, ``recipe_flush.json``, ``recipe_mallopt.json``,
``recipe_throughput.json``, ``recipe_per.json``, ``recipe_pair.json``, ``rgb_layout.json``,
``torch_compile.json``, ``train_throughput_issue9.json`` and ``train_throughput_s6_t1.json`` /
``train_throughput_s6_sb3_t2.json`` where present, and replaces the text between the THROUGHPUT
markers of bench/README.md:

    python bench/throughput_tables.py          # rewrite the section
    python bench/throughput_tables.py --check  # exit 1 if the README is out of date
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
BEGIN, END = "<!-- THROUGHPUT:BEGIN -->", "<!-- THROUGHPUT:END -->"


def _load(name: str):
    p = RESULTS / name
    if not p.exists():
        return None
    if p.suffix == ".jsonl":
        return [json.loads(x) for x in p.read_text().splitlines() if x.strip()]
    return json.loads(p.read_text())


def env_table() -> list[str]:
    recs = _load("env_speed.jsonl")
    if not recs:
        return ["*env_speed.jsonl: not measured yet.*"]
    s = recs[-1]
    lines = [
        f"**Env frames/s** (`env_speed.jsonl`: {s['summary']}, {s['rounds']} rounds of "
        f"{s['decisions']} decisions, {s['cpu']}):",
        "",
        "| variant | frames/s (median) | x stock |",
        "|---|---|---|",
    ]
    for k, v in s["median_frames_per_s"].items():
        lines.append(f"| {k} | {v:.0f} | {s['median_ratio_to_stock'][k]:.2f} |")
    ok = s["median_ratio_to_stock"]["fast+skip"] >= s["goal_fast_skip_vs_stock"]
    lines += ["", f"Goal fast+skip >= {s['goal_fast_skip_vs_stock']:.0f}x stock: "
              f"{'met' if ok else 'missed'}."]  # fmt: skip
    return lines


def learner_table() -> list[str]:
    recs = _load("learner_update.json")
    if not recs:
        return ["*learner_update.json: not measured yet.*"]
    head, s = recs[0], recs[-1]
    rounds = len({r["round"] for r in recs[1:-1]})
    lines = [
        f"**Learner** (`learner_update.json`: Double Dueling update, batch 32, {head['threads']} "
        f"thread, {rounds} rounds alternated, {head['cpu']}, torch {head['torch']}):",
        "",
        "| net | bf16 autocast | layout | fast kernels | update ms | greedy act ms |",
        "|---|---|---|---|---|---|",
    ]
    for k, v in s.items():
        if k == "summary":
            continue
        net, bf, layout, *fused = k.split(" ")  # files before fast_kernels have no 4th field
        fu = fused[0].split("=")[1] if fused else "False"
        lines.append(f"| {net} | {bf.split('=')[1]} | {layout} | {fu} | {v['update_ms']:.1f} | "
                     f"{v['act_ms']:.2f} |")  # fmt: skip
    comp = _load("torch_compile.json")
    if comp:
        lines += ["", f"`torch.compile` (`torch_compile.json`): compiling took "
                  f"{comp['compile_s']} s and the compiled update took "
                  f"{comp['update_ms_compiled=True']} ms against {comp['update_ms_compiled=False']}"
                  f" ms eager ({comp.get('note', '')})."]  # fmt: skip
    return lines


def recipe_table(name: str = "recipe_throughput.json") -> list[str]:
    recs = _load(name)
    if not recs:
        return [f"*{name}: not measured yet.*"]
    head = recs[0]
    runs = [r for r in recs if "variant" in r]
    lines = [
        f"**End to end** (`{name}`: `train()` on CarRacing, continuous basic5, "
        f"early stop 25, Double Dueling, {head['args']['steps']} agent steps per run, "
        f"{head['args'].get('rounds', 1)} round(s) alternated, {head['cpu']}; variants "
        "without `fast_kernels` in the file predate dqnlib.kernels: stock kernels; without "
        "`flush_denormal`, flushing: it came later, session 5):",
        "",
        "| variant | fast kernels | flush denormal | threads | env frames/s | act | update "
        "| env wait | other |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    faults = all("minor_faults_per_step" in r for r in runs)  # files from session 22 on
    if faults:
        lines[-2] += " keep freed memory | minor page faults / step | system CPU share |"
        lines[-1] += "---|---|---|"
    by: dict[str, list[dict]] = {}
    for r in runs:
        by.setdefault(r["variant"], []).append(r)
    for name, rs in by.items():
        fps = statistics.median(r["frames_per_s"] for r in rs)
        sh = {k: statistics.median(r["share_of_wall_time"][k] for r in rs)
              for k in rs[0]["share_of_wall_time"]}  # fmt: skip
        shares = " | ".join(f"{sh[k]:.0%}" for k in ("act", "update", "env wait", "other"))
        fast = rs[0].get("fast_kernels", False)
        flush = rs[0].get("flush_denormal", False)
        row = (f"| {name} | {'yes' if fast else 'no'} | {'yes' if flush else 'no'} | "
               f"{rs[0]['threads']} | {fps:.0f} | {shares} |")  # fmt: skip
        if faults:
            flt = statistics.median(r["minor_faults_per_step"] for r in rs)
            sys_share = statistics.median(r["system_s"] / (r["user_s"] + r["system_s"])
                                          for r in rs)  # fmt: skip
            row += (f" {'yes' if rs[0].get('keep_freed_memory') else 'no'} | {flt:.0f} | "
                    f"{sys_share:.0%} |")  # fmt: skip
        lines.append(row)
    best = max(statistics.median(r["frames_per_s"] for r in rs) for rs in by.values())
    lines += ["", f"Goal >= 1,000 env frames/s for the campaign recipe: "
              f"{'met' if best >= 1000 else 'missed'} (best variant {best:.0f})."]  # fmt: skip
    return lines


def _sb3_medians(name: str) -> tuple[dict[tuple[str, str], float], dict] | None:
    """(system, renderer) -> median env frames/s of a train_throughput file, and its args."""
    data = _load(name)
    if not data:
        return None
    recs = data["records"]
    fps: dict[tuple[str, str], list[float]] = {}
    for r in recs:
        if "system" in r and "discarded" not in r:
            fps.setdefault((r["system"], r["renderer"]), []).append(r["frames_per_s"])
    return {k: statistics.median(v) for k, v in fps.items()}, recs[0]["args"]


def _goal4(ratio: float) -> str:
    return f"{ratio:.2f}x (goal >= 4x: {'met' if ratio >= 4 else 'missed'})"


def sb3_table() -> list[str]:
    got = _sb3_medians("train_throughput_issue9.json")
    if not got:
        return ["*train_throughput_issue9.json: not measured yet.*"]
    med, a = got
    lines = [
        f"**dqnlib vs SB3** (`train_throughput_issue9.json`: Nature DQN, batch 32, train every 4,"
        f" buffer 50k, {a['steps']} agent steps, {a['threads']} torch threads; 'fast' is "
        "dqnlib's default env: fast renderer + render skip; dqnlib ran with the env worker on, "
        "its default when this was measured, before dqnlib.kernels and denormal flushing):",
        "",
        "| system | renderer | env frames/s |",
        "|---|---|---|",
    ]
    for (sysname, rend), v in sorted(med.items()):
        lines.append(f"| {sysname} | {rend} | {v:.1f} |")
    if ("dqnlib", "fast") in med and ("sb3", "stock") in med:
        ratio = med[("dqnlib", "fast")] / med[("sb3", "stock")]
        lines += ["", f"dqnlib default / SB3 stock = {_goal4(ratio)}."]
    return lines


def sb3_now_table() -> list[str]:
    """Session 6's re-measurement with today's defaults (fast kernels, denormal flushing, no
    env worker): both systems at 1 torch thread in one run (``train_throughput_s6_t1.json``),
    SB3 again at 2 threads right after (``train_throughput_s6_sb3_t2.json``)."""
    got = _sb3_medians("train_throughput_s6_t1.json")
    if not got:
        return ["*train_throughput_s6_t1.json: not measured yet.*"]
    med, a = got
    rows = [(sysname, rend, a["threads"], v) for (sysname, rend), v in sorted(med.items())]
    two = _sb3_medians("train_throughput_s6_sb3_t2.json")
    if two:
        rows += [(s, r, two[1]["threads"], v) for (s, r), v in sorted(two[0].items()) if s == "sb3"]
    lines = [
        "**dqnlib vs SB3, today's defaults** (`train_throughput_s6_t1.json`, then "
        "`train_throughput_s6_sb3_t2.json` right after: the same settings as above, "
        f"{a['steps']} agent steps, {a['rounds']} round(s); dqnlib with dqnlib.kernels, denormal "
        "flushing and no env worker, its defaults since sessions 4-5; SB3 also at 2 torch "
        "threads, its default on 2 cores):",
        "",
        "| system | renderer | torch threads | env frames/s |",
        "|---|---|---|---|",
    ]
    lines += [f"| {s} | {r} | {t} | {v:.1f} |" for s, r, t, v in rows]
    fast = med.get(("dqnlib", "fast"))
    if fast:
        sb3 = [(t, v) for s, r, t, v in rows if s == "sb3" and r == "stock"]
        if sb3:
            lines.append("")
            lines += [f"dqnlib default (1 thread) / SB3 stock at {t} thread(s) = {_goal4(fast / v)}"
                      + (" (same run)." if t == a["threads"] else " (the run after).")
                      for t, v in sb3]  # fmt: skip
    return lines


def denormal_table() -> list[str]:
    d = _load("denormal_update.json")
    if not d:
        return ["*denormal_update.json: not measured yet.*"]
    growth = ", ".join(
        f"{g['exp_avg_denormal']:.0%} after {g['updates']:,}" for g in d["prepare_growth"]
    )
    share = d["records"][0]["denormal_share_at_start"]["exp_avg"]
    lines = [
        "**Denormals** (`denormal_update.json`: Double Dueling update of the campaign's small "
        f"net, {d['args']['threads']} thread(s), {d['args']['rounds']} rounds alternated, "
        f"{d['cpu']}). A fresh agent trained on batches of a campaign run's replay with "
        "flushing off: share of Adam's first-moment entries that are denormal "
        f"{growth} updates; the timed state has {share:.0%}.",
        "",
        "| flush denormal | update ms | Adam step ms |",
        "|---|---|---|",
    ]
    for key, label in (("flush=False", "off (stock)"), ("flush=True", "on (fast kernels)")):
        row = d["summary"][key]
        lines.append(
            f"| {label} | {row['update_ms_median']:.1f} | {row['adam_step_ms_median']:.2f} |"
        )
    lines += ["", f"Update off / on: {d['summary']['update_ratio_off_over_on']:.2f}x."]
    return lines


def pair_table(name: str = "recipe_pair.json") -> list[str]:
    """Two trainings at once against one alone (recipe_throughput.py --pair)."""
    recs = _load(name)
    if not recs:
        return [f"*{name}: not measured yet.*"]
    head, summary = recs[0], recs[-1]
    runs = [r for r in recs if "variant" in r]
    lines = [
        f"**Two trainings at once** (`{name}`: each variant alone, then two copies at once, "
        f"{head['args']['steps']} agent steps per run, {head['args']['rounds']} round(s), "
        f"{head['cpu']}, 1 torch thread, no overlap; `pair_gain` is the median over rounds of "
        "the two copies' summed env frames/s over the lone run's):",
        "",
        "| variant | alone env frames/s | each of two at once | pair_gain |",
        "|---|---|---|---|",
    ]
    for v, gain in summary["pair_gain"].items():
        one = statistics.median(r["frames_per_s"] for r in runs
                                if r["variant"] == v and r["at_once"] == 1)  # fmt: skip
        two = statistics.median(r["frames_per_s"] for r in runs
                                if r["variant"] == v and r["at_once"] == 2)  # fmt: skip
        lines.append(f"| {v} | {one:.0f} | {two:.0f} | {gain:.2f} |")
    return lines


def rgb_layout_table(name: str = "rgb_layout.json") -> list[str]:
    """The RGB update on (B, S, H, W, 3) batches against channel-first ones (rgb_layout.py)."""
    recs = _load(name)
    if not recs:
        return [f"*{name}: not measured yet.*"]
    head, summary = recs[0], recs[-1]
    rounds = len([r for r in recs if r.get("layout") == "hwc"])
    return [
        f"**RGB replay layout** (`{name}`: the 900 recipe's Double DQN update, batch "
        f"{head['batch']}, {head['threads']} thread, RGB stacks {tuple(head['obs_shape'])}, "
        f"{rounds} rounds alternated, {head['cpu']}; losses equal bit for bit: "
        f"{'yes' if head['losses_equal'] else 'NO'}):",
        "",
        "| batch layout | update ms (median) |",
        "|---|---|",
        f"| (B, S, H, W, 3), the env's | {summary['hwc']:.1f} |",
        f"| (B, S, 3, H, W), channel-first replay | {summary['chw']:.1f} |",
        "",
        f"Channel-first / env layout: {summary['ratio_chw_to_hwc']:.2f}x.",
    ]


def section() -> str:
    parts = [env_table(), learner_table(), denormal_table(), recipe_table(),
             recipe_table("recipe_kernels.json"), recipe_table("recipe_flush.json"),
             recipe_table("recipe_mallopt.json"), recipe_table("recipe_per.json"), pair_table(),
             rgb_layout_table(), sb3_table(),
             sb3_now_table()]  # fmt: skip
    body = "\n\n".join("\n".join(p) for p in parts)
    note = "<!-- generated by bench/throughput_tables.py from bench/results/ -->"
    return f"{BEGIN}\n{note}\n\n{body}\n\n{END}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true")
    a = p.parse_args(argv)
    readme = HERE / "README.md"
    text = readme.read_text()
    new = section()
    if BEGIN in text:
        start, end = text.index(BEGIN), text.index(END) + len(END)
        updated = text[:start] + new + text[end:]
    else:
        updated = text.rstrip() + "\n\n## Throughput (issue 9)\n\n" + new + "\n"
    if a.check:
        return int(updated != text)
    readme.write_text(updated)
    return 0


if __name__ == "__main__":
    sys.exit(main())
