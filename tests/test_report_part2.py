"""Part II of the report and the README front page: the two-level bootstrap of the success
rates, the verdicts that follow their intervals, the prose checks that stop the build, the
generalisation section, and the README's generated blocks (README.md and results/README.md)."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "report"))

from reportgen.context import Context  # noqa: E402
from reportgen.part2 import (  # noqa: E402
    part2_data,
    rn_configs,
    rn_goal_sentence,
    rn_pooled,
    rn_rate_txt,
)
from reportgen.part2_facts import ClaimError, layouts_facts  # noqa: E402
from reportgen.readme import (  # noqa: E402
    GIF_BEGIN,
    SUMMARY_BEGIN,
    gif_caption,
    readme_with_table,
    results_readme,
    results_readme_path,
)
from reportgen.runs import discover  # noqa: E402
from reportgen.stats import estimate  # noqa: E402


def robot_run(
    root, name, scenario, mode, seed, successes, n=500, campaign="part2", fail="collision"
):
    """A robot run dir as reportgen reads it: config, one episode, the held-out outcomes."""
    d = root / "robotnav" / campaign / name
    d.mkdir(parents=True)
    env = {"name": "robotnav", "scenario": scenario, "mode": mode}
    meta = {"env": env, "dqn": {"double": True, "dueling": True}, "seed": seed,
            "total_steps": 100, "completed": True}  # fmt: skip
    (d / "config.json").write_text(json.dumps(meta))
    (d / "episodes.csv").write_text(
        "episode,steps,frames,return,length,epsilon,wall_time\n0,100,100,1.0,100,0.1,1.0\n"
    )
    held = {"outcomes": ["success"] * successes + [fail] * (n - successes)}
    last = {"outcomes": held["outcomes"][1:] + [fail]}  # the last weights: one goal fewer
    ev = {"best": {"held_out": held}, "final": {"held_out": last}}
    (d / "eval.json").write_text(json.dumps(ev))


MAP = ("obstacles", "PoseAndLocalMapInline")


def test_goal_sentences_use_the_two_level_bootstrap_and_name_the_target_as_ours(tmp_path):
    # Borders only: 498, 499, 500 of 500: the seed mean 99.8 %; obstacles: 3 x 470 = 94.0 %.
    for seed, k in enumerate((498, 499, 500)):
        robot_run(tmp_path, f"e-empty_pose-s{seed}", "empty", "PoseOnly", seed, k)
    for seed in range(3):
        robot_run(tmp_path, f"o-obstacles_map-s{seed}", *MAP, seed, 470)
    ctx = Context(results=tmp_path)
    d = part2_data(ctx)
    configs = rn_configs(discover(ctx, "robotnav"))
    cfg = next(c for c in configs if "e-empty" in c)
    p = rn_pooled(configs[cfg])
    m, lo, hi = estimate(p["groups"])  # seeds, then pairs: the interval Part I uses
    assert rn_rate_txt(p) == f"99.8 % [{100 * lo:.1f}, {100 * hi:.1f}]"
    empty = next(t for t in d["summary"] if "borders only" in t)
    obst = next(t for t in d["summary"] if "obstacles" in t)
    assert "99.8 % of 1500 held-out pairs (95 % CI" in empty and "Wilson" not in empty
    assert ("our target of 99 % is met" in empty) == (lo >= 0.99)
    assert "94.0 %" in obst and "our target of 95 % is not met" in obst
    full = rn_goal_sentence(cfg, configs[cfg], p)
    assert "per seed 99.6 %, 99.8 %, 100.0 %" in full
    assert all("goal of" not in t for t in d["summary"])  # "our target", never the brief's


def test_seed_spread_widens_the_interval_beyond_the_pooled_pairs(tmp_path):
    # Same pooled rate (75 %), seeds far apart (50 / 100 %) or alike (75 / 75 %).
    for seed, k in enumerate((250, 500)):
        robot_run(tmp_path, f"a-obstacles_map-s{seed}", *MAP, seed, k)
    for seed in range(2):
        robot_run(tmp_path, f"b-obstacles_map-s{seed}", *MAP, seed, 375, campaign="part2_long")
    configs = rn_configs(discover(Context(results=tmp_path), "robotnav"))
    width = {
        c: (lambda e: e[2] - e[1])(estimate(rn_pooled(m)["groups"])) for c, m in configs.items()
    }
    assert width["part2/a-obstacles_map"] > 5 * width["part2_long/b-obstacles_map"]


def test_a_longer_recipe_is_compared_on_the_same_seeds(tmp_path):
    for seed in range(3):
        robot_run(tmp_path, f"o-obstacles_map-s{seed}", *MAP, seed, 470)
    for seed in range(2):
        robot_run(tmp_path, f"o-obstacles_map-s{seed}", *MAP, seed, 490, campaign="part2_long")
    d = part2_data(Context(results=tmp_path))
    (row,) = d["compare"]["rows"]
    assert row[2] == "same seeds (2)" and row[3:5] == ["98.0 %", "94.0 %"]
    assert row[5].startswith("+4.0 [") and row[6] == "A more goals"
    (long,) = d["summary"]
    assert "98.0 % of 1000" in long and "our target of 95 % is met" in long
    assert "(only 2 seed(s); the target asks for 3)" in long


def test_the_build_stops_where_the_prose_no_longer_holds(tmp_path):
    # PoseOnly beats the map among obstacles: "the local map reaches more goals" is false.
    for seed in range(3):
        robot_run(tmp_path, f"o-obstacles_map-s{seed}", *MAP, seed, 100)
        robot_run(tmp_path, f"40k-o-obstacles_pose-s{seed}", "obstacles", "PoseOnly", seed, 400)
    with pytest.raises(ClaimError, match="the local map reaches more goals"):
        part2_data(Context(results=tmp_path))


def test_failures_that_are_timeouts_stop_the_build(tmp_path):
    for seed in range(3):
        robot_run(tmp_path, f"o-obstacles_map-s{seed}", *MAP, seed, 470, fail="timeout")
    with pytest.raises(ClaimError, match="collisions more often than timeouts"):
        part2_data(Context(results=tmp_path))


def test_the_worlds_section_reads_the_layouts_summary_only_where_committed(tmp_path):
    ctx = Context(results=tmp_path, report=tmp_path / "report")
    assert layouts_facts(ctx) is None
    g = {"runs": ["a", "b", "c"], "test_layouts": [1, 2], "pairs_per_layout": 50,
         "brief_pairs": 500, "layouts": {"mean": 0.8, "ci": [0.7, 0.85]},
         "brief": {"mean": 0.95, "ci": [0.93, 0.97]},
         "per_seed": {"layouts": [0.8, 0.75, 0.85], "brief": [0.95, 0.94, 0.96]}}  # fmt: skip
    (tmp_path / "robotnav").mkdir()
    (tmp_path / "robotnav" / "layouts_summary.json").write_text(
        json.dumps({"groups": {"brief's world, 150k": g}})
    )
    f = layouts_facts(ctx)
    assert f["n_layouts"] == 2 and f["fig"] is None  # no figure committed: none shown
    assert f["table"]["rows"][0][2] == "80.0 % [70.0, 85.0]"
    assert "a real drop" in f["text"][0]


def test_the_readme_and_results_readme_are_current():
    """Both generated files match the committed runs (the build writes them)."""
    ctx = Context().committed()
    text = (ROOT / "README.md").read_text()
    assert readme_with_table(ctx, text) == text, (
        "README.md is stale: run python report/build_report.py --committed"
    )
    res = results_readme_path(Context())
    assert res.is_file() and res.read_text() == results_readme(ctx), (
        "results/README.md is stale: run python report/build_report.py --committed"
    )


def test_readme_front_page_for_a_newcomer():
    text = (ROOT / "README.md").read_text()
    first = text[: text.index("## Results at a glance") + 2000]
    assert "## Two commands" in first and SUMMARY_BEGIN in first
    assert text.index(GIF_BEGIN) < text.index("## Train from the command line")
    # the per-run table lives in results/README.md; the front page's table stays small
    table = text.split(SUMMARY_BEGIN, 1)[1].split("<!--", 1)[0]
    assert 3 <= sum(line.startswith("| ") for line in table.splitlines()) <= 12
    for bad in (r"[Ss]ession [0-9]+", r"[Ii]ssue [0-9]+"):
        hits = [m.group(0) for m in re.finditer(bad, text)]
        assert not hits, hits


def test_the_gif_caption_names_the_run_its_record_names(tmp_path):
    (tmp_path / "report" / "figures").mkdir(parents=True)
    ctx = Context(root=tmp_path)
    assert "notebook 01" in gif_caption(ctx)
    rec = tmp_path / "report" / "figures" / "carracing_best_agent.json"
    run = "results/carracing/part1_900_levers/tile_skip=true-double-continuous-s2"
    rec.write_text(json.dumps({"run": run, "return": 923.4, "decisions": 192}))
    cap = gif_caption(ctx)
    assert cap.startswith("`part1_900_levers/tile_skip=true-double-continuous-s2` greedy")
    assert "(return 923 in 192 decisions):" in cap
