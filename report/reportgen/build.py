"""The build: every section's data -> report/data.json -> typst -> report/report.pdf, then the
README's generated blocks.

    python report/build_report.py              # data.json, figures, report.pdf, README blocks
    python report/build_report.py --committed  # the same from the runs git tracks only
"""

from __future__ import annotations

import json
from pathlib import Path

from .bench import bench_data
from .context import Context
from .figures import (
    fig_campaign_curves,
    fig_curves,
    fig_epsilon,
    fig_eval,
    fig_levers900,
    fig_q_estimates,
    fig_rn_network,
    figure,
    notebook_figure,
)
from .part1 import part1_data
from .part2 import part2_data
from .readme import update_readme
from .runs import discover, is_study
from .text import code, esc


def pending_text(ctx: Context, specs: list[Path] | None = None) -> str:
    """For the conclusion: per campaign spec (``specs``, by default every one in
    ``ctx.experiments``) with runs still to come, how many of the runs it trains are done
    (trained and evaluated, in ``ctx.results``: with --committed, the committed ones)."""
    from dqnlib.campaign import parse_spec, run_state

    parts = []
    for spec in specs if specs is not None else sorted(ctx.experiments.glob("*.toml")):
        try:
            c = parse_spec(spec, results=ctx.results)
        except (OSError, ValueError) as e:
            parts.append(f"{code(spec.name)} unreadable ({esc(str(e))})")
            continue
        own = [r for r in c.runs if c.trains(r)]
        done = sum(run_state(c, r)[0] == "done" for r in own)
        if done < len(own):
            parts.append(f"{code(spec.name)}: {done} of {len(own)} runs done")
    if not parts:
        return "Every run that the campaign specs in `experiments/` plan is committed."
    return "Runs still to come: " + "; ".join(parts) + "."  # the sections they fill say so


def build_data(ctx: Context) -> dict:
    """Everything the template prints that depends on a run: data.json's content. Draws the
    report's figures into ``ctx.figures``."""
    car = [r for r in discover(ctx, "carracing") if not is_study(r)]
    rn = discover(ctx, "robotnav")
    data = {
        "p1": part1_data(ctx),
        "p2": part2_data(ctx),
        "pending": pending_text(ctx),
        "bench": bench_data(ctx),
        "fig": {
            "car_network": notebook_figure(ctx, "carracing_network.png"),
            "car_obs": notebook_figure(ctx, "carracing_observation.png"),
            "car_curves": figure(ctx, fig_curves(ctx, car), "no CarRacing run committed yet"),
            "car_eval": figure(ctx, fig_eval(ctx, car), "no CarRacing run evaluated yet"),
            "car_eps": figure(ctx, fig_epsilon(ctx, car), "no CarRacing run committed yet"),
            "car_q": figure(ctx, fig_q_estimates(ctx, car), "no run logs Q estimates yet"),
            "car_campaign": figure(
                ctx, fig_campaign_curves(ctx, car), "no campaign run logs validation yet"
            ),
            "car_levers": figure(
                ctx,
                fig_levers900(ctx, discover(ctx, "carracing")),
                "no lever run has validated yet",
            ),
            "rn_network": figure(ctx, fig_rn_network(ctx, rn), "no robot run committed yet"),
            "rn_scenarios": notebook_figure(ctx, "robotnav_scenarios.png"),
            "rn_curves": notebook_figure(ctx, "robotnav_learning_curves.png"),
            "rn_traj": notebook_figure(ctx, "robotnav_trajectories.png"),
            "rn_levers": notebook_figure(ctx, "robotnav_levers.png"),
        },
    }
    return data


def figure_files(data: dict) -> list[str]:
    """The figure files data.json references (relative to the report folder)."""
    return [f["file"] for f in data["fig"].values() if f["file"]]


def compile_pdf(ctx: Context, out: Path | None = None, data: dict | None = None) -> Path:
    """report.typ -> PDF (``out``, by default report.pdf beside it); ``data`` (else the report
    folder's data.json) is handed to the template directly."""
    import typst

    out = out or ctx.report / "report.pdf"
    inputs = {"data": json.dumps(data)} if data is not None else {}
    typst.compile(
        str(ctx.report / "report.typ"),
        output=str(out),
        root=str(ctx.report),  # the template and its figures; a copy of report/ builds alone
        ignore_system_fonts=True,  # only the wheel's fonts: the same PDF on every machine
        sys_inputs=inputs,
    )
    return out


def main(argv: list[str] | None = None, ctx: Context | None = None) -> int:
    """Build data.json, the PDF and the README's blocks in ``ctx`` (by default this checkout);
    ``--committed``: from the runs as git's index holds them (e.g. one training right now)."""
    argv = argv or []
    ctx = ctx or Context()
    if "--committed" in argv:
        ctx = ctx.committed()
    data = build_data(ctx)
    text = json.dumps(data, indent=1, ensure_ascii=False) + "\n"
    path = ctx.report / "data.json"
    if not path.is_file() or path.read_text() != text:
        path.write_text(text)
        print("wrote report/data.json")
    pdf = compile_pdf(ctx)
    from pypdf import PdfReader

    print(f"wrote {pdf.relative_to(ctx.root)} ({len(PdfReader(pdf).pages)} pages)")
    if update_readme(ctx):
        print("updated the README results table")
    return 0
