"""The report: built with typst from results/, <= 15 pages, every figure it references exists, the
README's results table is current, and the sentences that compare numbers follow the numbers."""

from __future__ import annotations

import doctest
import importlib
import pkgutil
import re
import shutil
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "report"))

import build_report  # noqa: E402
import reportgen  # noqa: E402
from reportgen.bench import bench_data  # noqa: E402
from reportgen.build import build_data, compile_pdf, figure_files, main, pending_text  # noqa: E402
from reportgen.context import Context  # noqa: E402
from reportgen.figures import fig_levers900, levers900_curves  # noqa: E402
from reportgen.goals import ADOPTED, CAMPAIGNS, FILES  # noqa: E402
from reportgen.laps import lap_analysis_txt  # noqa: E402
from reportgen.levers import lever_runs_txt, r900_data, rgb_lever_txt  # noqa: E402
from reportgen.methods import (  # noqa: E402
    campaign_table,
    method_pairs,
    q_gap_sentences,
    randomized_data,
    randomized_pairs,
)
from reportgen.part2 import part2_data, rn_configs, rn_labels  # noqa: E402
from reportgen.pilot import mode_scale_sentence  # noqa: E402
from reportgen.readme import (  # noqa: E402
    readme_cells,
    readme_goals,
    readme_table,
    readme_with_table,
    run_times_text,
)
from reportgen.runs import (  # noqa: E402
    METHOD_NAMES,
    Run,
    budget_txt,
    control_of,
    discover,
    eval_groups,
    group_cells,
    is_study,
    seeds_budget_txt,
)
from reportgen.stats import boot_means, compare, estimate  # noqa: E402
from reportgen.study import study_spec_data, training_length_text  # noqa: E402
from reportgen.text import fmt, load  # noqa: E402
from reportgen.towards900 import goal900_sentences, goal900_verdict, spec_seeds  # noqa: E402


@pytest.fixture(scope="module")
def report_copy(tmp_path_factory):
    """A copy of report/ (template, references, the notebooks' figures) for the build to write
    its figures into, so the tests leave the work tree's report/figures as they found them."""
    import shutil

    d = tmp_path_factory.mktemp("report")
    for path in [*(ROOT / "report").glob("*.typ"), ROOT / "report" / "refs.yml"]:
        shutil.copy2(path, d / path.name)
    shutil.copytree(ROOT / "report" / "figures", d / "figures")
    return d


@pytest.fixture(scope="module")
def data(report_copy):
    before = {f: f.stat().st_mtime_ns for f in (ROOT / "report" / "figures").glob("*")}
    built = build_data(Context(report=report_copy))  # its figures into the copy
    after = {f: f.stat().st_mtime_ns for f in (ROOT / "report" / "figures").glob("*")}
    assert after == before, "build_data wrote into the work tree's report/figures"
    return built


ONE_EPISODE = "episode,steps,frames,return,length,epsilon,wall_time\n0,10,40,1.0,10,0.1,1.0\n"


def car_run(d: Path, meta: dict, evals: dict | None = None, text: dict | None = None) -> Path:
    """A CarRacing run dir as build_report reads it: config.json (``meta``), a one-episode
    episodes.csv, the eval files (name -> dict) and other text files (name -> content)."""
    import json

    d.mkdir(parents=True)
    (d / "config.json").write_text(json.dumps(meta))
    (d / "episodes.csv").write_text(ONE_EPISODE)
    for name, ev in (evals or {}).items():
        (d / name).write_text(json.dumps(ev))
    for name, body in (text or {}).items():
        (d / name).write_text(body)
    return d


def test_pdf_builds_within_15_pages_with_its_figures(data, report_copy, tmp_path):
    pypdf = pytest.importorskip("pypdf")
    pdf = compile_pdf(Context(report=report_copy), tmp_path / "report.pdf", data=data)
    reader = pypdf.PdfReader(pdf)
    assert 1 <= len(reader.pages) <= 15, len(reader.pages)
    files = figure_files(data)
    assert files, "the report references no figure"
    for f in files:
        assert (report_copy / f).is_file(), f
    # every image() in the template goes through data["fig"]; none is a literal path
    for path in (ROOT / "report").glob("*.typ"):
        assert not re.search(r'image\("', path.read_text()), path.name
    text = " ".join(p.extract_text() for p in reader.pages)
    for needle in (r"Table\s+1\b", r"Figure\s+1\b", "References", "Part II", r"\(7\)"):
        assert re.search(needle, text), needle


def test_readme_results_table_is_current():
    ctx = Context()
    text = ctx.readme.read_text()
    # A run training right now in this checkout (checkpoint.pt, budget not reached: never the
    # case in a clean clone, which has no checkpoints) changes its row every episode.
    live = [
        r.name
        for part in ("carracing", "robotnav")
        for r in discover(ctx, part)
        if (r.path / "checkpoint.pt").is_file() and not r.completed
    ]

    def settled(t: str) -> list[str]:
        return [line for line in t.splitlines() if not any(f"`{n}`" in line for n in live)]

    if settled(readme_with_table(ctx, text)) == settled(text):
        return
    # Runs not yet in git (another session's work in this checkout): the committed README is
    # right if it matches the committed runs (a clean clone has no others).
    assert readme_with_table(ctx.committed(), text) == text, (
        "README results table is stale: run python report/build_report.py --committed"
    )


def test_runs_that_stopped_early_are_labelled(data):
    # Part I: one row per cell (its seeds); it says "stopped at" iff one of them stopped early.
    rows = data["p1"]["runs"]["rows"]
    ctx = Context()  # the runs the build read
    runs = [r for r in discover(ctx, "carracing") if not is_study(r)]
    cells = group_cells(runs)
    assert len(rows) == len(cells)
    for row, members in zip(rows, cells.values(), strict=True):
        if len(members) == 1:
            assert row[0] == members[0].name
        else:
            assert row[0].endswith("-s*") and row[4] == ", ".join(str(m.seed) for m in members)
        stopped = any(not m.completed for m in members)
        assert ("stopped at" in " ".join(row)) == stopped, row[0]
    # The per-cell evaluation, scenario and Q-bias tables mark such a cell too.
    for key in ("eval", "per_scenario", "q_table"):
        for row in (data["p1"][key] or {"rows": []})["rows"]:
            members = cells[row[0].removesuffix(" (stopped early)")]
            stopped = any(not m.completed for m in members)
            assert row[0].endswith(" (stopped early)") == stopped, (key, row[0])
    # Part II: one row per configuration (its seeds); it says "stopped at" iff a seed did.
    rows = data["p2"]["runs"]["rows"]
    configs = rn_configs(discover(ctx, "robotnav"))
    labels = rn_labels(configs)  # the ablation runs are the changes table's, not configurations
    configs = {c: m for c, m in configs.items() if m[0].campaign != "ablation"}
    assert [r[0] for r in rows] == [labels[c] for c in configs]
    for row, members in zip(rows, configs.values(), strict=True):
        assert ("stopped at" in " ".join(row)) == any(not m.completed for m in members), row[0]


def test_compare_picks_the_verb_from_the_interval():
    hi = compare("A", [[100, 110, 120] * 10], "B", [[0, 10, 20] * 10], "here")
    lo = compare("B", [[0, 10, 20] * 10], "A", [[100, 110, 120] * 10], "here")
    tie = compare("A", [[0, 100] * 3], "B", [[10, 90] * 3], "here")
    assert "higher" in hi and "lower" in lo and "cannot be told apart" in tie
    assert "CI" in hi and "n = 1 seed × 30 tracks" in hi


def test_bootstrap_is_reproducible_and_pools_seeds():
    a = estimate([[1.0, 2.0, 3.0], [10.0, 11.0]])
    assert a == estimate([[1.0, 2.0, 3.0], [10.0, 11.0]])
    assert a[0] == pytest.approx((2.0 + 10.5) / 2)
    assert a[1] < a[0] < a[2]


def test_doctests_of_the_generator():
    mods = [importlib.import_module(f"reportgen.{m.name}")
            for m in pkgutil.iter_modules(reportgen.__path__) if m.name != "__main__"]  # fmt: skip
    results = [doctest.testmod(m) for m in [reportgen, *mods]]
    assert sum(r.failed for r in results) == 0
    assert sum(r.attempted for r in results) > 0


def test_the_entry_point_runs_the_packages_build():
    assert build_report.main is main and build_report.Context is Context


def test_env_changes_file_becomes_a_table(tmp_path):
    import json

    part = tmp_path / "robotnav"
    part.mkdir()
    (part / "env_changes.json").write_text(
        json.dumps([{"change": "turn in place", "why": "w", "before": "1 %", "after": "2 %"}])
    )
    ctx = Context(results=tmp_path)
    d = part2_data(ctx)
    assert d["changes"]["rows"] == [["turn in place", "w", "1 %", "2 %"]]
    assert d["runs"]["rows"] == []  # no runs there: the sections say so, nothing breaks


def _robot_run(root, name, scenario, mode, seed, successes, n=500, campaign="part2"):
    import json

    d = root / "robotnav" / campaign / name
    d.mkdir(parents=True)
    env = {"name": "robotnav", "scenario": scenario, "mode": mode}
    meta = {"env": env, "dqn": {"double": True, "dueling": True}, "seed": seed,
            "total_steps": 100, "completed": True}  # fmt: skip
    (d / "config.json").write_text(json.dumps(meta))
    (d / "episodes.csv").write_text(
        "episode,steps,frames,return,length,epsilon,wall_time\\n0,100,100,1.0,100,0.1,1.0\\n"
    )
    held = {"outcomes": ["success"] * successes + ["collision"] * (n - successes)}
    ev = {"best": {"held_out": held}, "final": {"held_out": held}}
    (d / "eval.json").write_text(json.dumps(ev))


# Part II's goal sentences, comparisons and prose checks: tests/test_report_part2.py


def test_campaign_table_shows_mean_and_iqm_of_the_finished_seeds(tmp_path):

    # One finished seed of part1's DQN cell: 50 static returns 0..49 and 50 random 50..99.
    # Mean 49.5; IQM = mean of the middle half (25..74) = 49.5 as well. A second cell whose
    # returns are 0 x 75 and 1000 x 25: mean 250, IQM = mean of sorted[25:75] = 0.
    def run(name, returns, double):
        env = {"name": "carracing", "continuous": False}
        meta = {"env": env, "dqn": {"double": double, "dueling": False}, "seed": 0,
                "total_steps": 10, "completed": True}  # fmt: skip
        ev = {"static": {"returns": returns[:50]}, "randomized": {"returns": returns[50:]},
              "policy": "best"}  # fmt: skip
        car_run(tmp_path / "carracing" / "part1" / name, meta, {"eval_100.json": ev})

    run("dqn-discrete-s0", list(range(100)), False)
    run("double-discrete-s0", [0.0] * 75 + [1000.0] * 25, True)
    ctx = Context(results=tmp_path)
    cells = group_cells(discover(ctx, "carracing"))
    rows = campaign_table(cells)["rows"]
    assert [r[1] for r in rows] == ["DQN", "Double DQN"]
    assert (
        rows[0][4] == "1 of 1" and rows[0][5].startswith("50 [") and rows[0][6].startswith("50 [")
    )
    assert rows[1][5].startswith("250 [") and rows[1][6].startswith("0 [") and rows[1][7] == "–"


def test_readme_rows_keep_study_values_apart_and_split_the_test_colours(tmp_path):

    # Two seeds of one campaign cell (static 100 / 300, random 0 / 20: means 200 and 10) and a
    # study with two values of one factor, seed 0 each (static all 500 / all 700). The study's
    # values share method, mode and colours, yet each is a row of its own: never pooled as seeds.
    def run(campaign, name, static, randomized):
        meta = {"env": {"name": "carracing", "continuous": False}, "seed": int(name[-1]),
                "dqn": {"double": True, "dueling": True}, "total_steps": 10, "steps_done": 10,
                "completed": True}  # fmt: skip
        ev = {"static": {"returns": static}, "randomized": {"returns": randomized},
              "policy": "best"}  # fmt: skip
        car_run(tmp_path / "carracing" / campaign / name, meta, {"eval_100.json": ev})

    run("part1", "double_dueling-discrete-s0", [100.0] * 50, [0.0] * 50)
    run("part1", "double_dueling-discrete-s1", [300.0] * 50, [20.0] * 50)
    run("part1_study", "gamma=0.9-double_dueling-discrete-s0", [500.0] * 50, [5.0] * 50)
    run("part1_study", "gamma=0.95-double_dueling-discrete-s0", [700.0] * 50, [7.0] * 50)
    ctx = Context(results=tmp_path)
    cells = readme_cells(discover(ctx, "carracing"))
    assert list(cells) == [
        "part1/double_dueling-discrete",
        "part1_study/gamma=0.9-double_dueling-discrete",
        "part1_study/gamma=0.95-double_dueling-discrete",
    ]
    rows = [line for line in readme_table(ctx).splitlines() if line.startswith("| I ")]
    assert len(rows) == 3
    assert "(2 of 2 seeds done)" in rows[0]
    both = "200 [100, 300] standard; 10 [0, 20] random colours (100 + 100 tracks, 2 seeds)"
    assert both in rows[0]
    assert "500 [500, 500] standard; 5 [5, 5] random colours (50 + 50 tracks)" in rows[1]
    assert "700 [700, 700] standard" in rows[2]


def test_a_readme_row_names_the_seeds_its_spec_closed(tmp_path):
    # a campaign of 3 planned seeds: seed 0 closed at 5 of 10 steps, seed 1 complete, seed 2
    # not started; the row counts 1 of 3 done and names seed 0 as closed
    camp = tmp_path / "carracing" / "camp"
    for seed, done in ((0, False), (1, True)):
        meta = {"env": {"name": "carracing", "continuous": False}, "seed": seed,
                "dqn": {"double": True, "dueling": False}, "total_steps": 10,
                "steps_done": 10 if done else 5, "completed": done}  # fmt: skip
        car_run(camp / f"double-discrete-s{seed}", meta)
    spec = ('name = "camp"\nenv = "carracing"\nsteps = 10\nmethods = ["double"]\n'
            'seeds = [0, 1, 2]\n[modes.discrete]\ncontinuous = false\n'
            '[closed]\n"double-discrete-s0" = "lost"\n')  # fmt: skip
    (camp / "spec.toml").write_text(spec)
    ctx = Context(results=tmp_path)
    (row,) = [ln for ln in readme_table(ctx).splitlines() if ln.startswith("| I ")]
    assert "`camp/double-discrete-s*` (1 of 3 seeds done, seed 0 closed before the budget)" in row
    (camp / "spec.toml").write_text(spec.split("[closed]")[0])
    (row,) = [ln for ln in readme_table(ctx).splitlines() if ln.startswith("| I ")]
    assert "(1 of 3 seeds done)" in row


def test_q_bias_pairs_count_only_runs_that_finished_their_budget(tmp_path):

    # One campaign, discrete mode: DQN's Q(s0) sits 50 above the discounted return at its last
    # 3 validations, Double DQN's 50 below, both complete: one pair, DQN above. Dueling DQN also
    # sits 50 below, but it stopped before its budget: its pairs are not on equal terms.
    def run(name, double, dueling, gap, completed=True):
        meta = {"env": {"name": "carracing", "continuous": False}, "seed": 0,
                "dqn": {"double": double, "dueling": dueling}, "total_steps": 30,
                "steps_done": 30 if completed else 10, "completed": completed}  # fmt: skip
        rows = [f"{k * 10},100,{100 + gap},100" for k in range(1, 4)]
        val = "steps,mean,q_start,g_start\n" + "\n".join(rows) + "\n"
        car_run(tmp_path / "carracing" / "camp" / name, meta, text={"validation.csv": val})

    run("dqn-discrete-s0", False, False, 50.0)
    run("double-discrete-s0", True, False, -50.0)
    run("dueling-discrete-s0", False, True, -50.0, completed=False)
    ctx = Context(results=tmp_path)
    cells = group_cells(discover(ctx, "carracing"))
    assert len(method_pairs(cells)) == 3
    (text,) = q_gap_sentences(cells)
    assert "Of the 1 equal-terms pairs" in text and "1 differ in this bias" in text
    assert "DQN above Double DQN (discrete, standard colours)" in text
    assert "Dueling" not in text.split("@tab:methods", 1)[1]


def test_the_900_section_reads_the_recipe_and_each_levers_status_from_the_runs(tmp_path):
    # No 900 run is committed (an empty results tree) but one run that uses dropout and an lr
    # schedule: those two levers say so, the others that no run uses them.
    meta = {"env": {"name": "carracing", "continuous": False}, "seed": 0, "total_steps": 10,
            "dqn": {"double": False, "dueling": False, "dropout": 0.2, "lr_end": 1e-5,
                    "lr_decay_steps": 10}, "completed": True}  # fmt: skip
    car_run(tmp_path / "carracing" / "camp" / "dqn-discrete-s0", meta)
    # the spec's [closed] run, stopped and evaluated: closed, not done
    closed = {"env": {"name": "carracing", "continuous": True, "randomize": True}, "seed": 0,
              "total_steps": 750_000, "steps_done": 600, "completed": False,
              "dqn": {"double": True, "dueling": False}}  # fmt: skip
    evals = {"eval.json": {"policy": "best"}, "eval_200.json": {"policy": "best"}}
    car_run(tmp_path / "carracing" / "part1_900" / "randomized-double-continuous-s0", closed,
            evals)  # fmt: skip
    # the recipe's, the RGB recipe's and the study's specs, no levers spec
    experiments = tmp_path / "experiments"
    experiments.mkdir()
    for name in ("part1_900", "part1_900_rgb", "part1_study"):
        shutil.copy2(ROOT / "experiments" / f"{name}.toml", experiments)
    ctx = Context(results=tmp_path, report=tmp_path, experiments=experiments)
    counts = study_spec_data(ctx)["counts"]  # the study's runs: none done here
    out = r900_data(ctx, discover(ctx, "carracing"), ["The goal sentence."], counts)
    intro = out["text"][0]
    assert "Double DQN in continuous mode through `race8` for 750,000 agent steps" in intro
    assert "(3,000,000 env frames at action repeat 4)" in intro
    assert (
        "0 of its 6 runs are done; `randomized-double-continuous-s0` is closed before its "
        "budget (its checkpoint did not survive into the fresh" in intro
    )
    assert out["text"][1] == "The goal sentence."
    status = {row[0]: row[2] for row in out["levers"]["rows"]}
    assert status["dropout"] == "used by 1 run (camp/dqn-discrete-s0), not compared"
    assert status["learning-rate schedule"].startswith("used by 1 run")
    assert status["gradient steps per decision"] == "not measured: no committed run uses it"
    assert "frame_stack 0 of 4 runs done" in status["frame stack, action repeat"]
    # no levers spec here: the batch-size row is the study's factor only
    assert status["batch size"] == (
        "factor of the hyperparameter study (discrete baseline): batch_size 0 of 4 runs done"
    )
    assert all("`" not in cell for row in out["levers"]["rows"] for cell in row)


def test_the_900_goal_sentence_reads_the_runs(tmp_path):
    import json

    # Seeds 0 and 1 of the 900 recipe: 100 static returns each, all 950 / all 880 (pooled mean
    # 915, but seed 1 alone is below 900: the interval over seeds straddles 900); a randomized
    # run whose 100 random-colour returns are all 820 (every resample 820: met).
    def run(name, static, randomized, train_random=False):
        env = {"name": "carracing", "continuous": True, "action_set": "race8",
               "randomize": train_random}  # fmt: skip
        meta = {"env": env, "dqn": {"double": True, "dueling": True}, "seed": int(name[-1]),
                "total_steps": 10, "completed": True}  # fmt: skip
        d = car_run(tmp_path / "carracing" / "part1_900" / name, meta)
        # episode lengths in decisions (action repeat 4: 250 = the 1000-frame limit): seed 0
        # ends 30 of its 100 static episodes early, seed 1 none
        ends = [200] * 30 + [250] * 70 if name.endswith("s0") else [250] * 100
        ev = {"static": {"returns": static, "lengths": ends},
              "randomized": {"returns": randomized}, "policy": "best"}  # fmt: skip
        (d / "eval_200.json").write_text(json.dumps(ev))

    # the action-set pilot's scripted driver, for scale
    pilot = {"summary": {"shared": {"race8": {"tracks": 20, "mean_return": 880.0,
                                              "ci95": [860.0, 900.0]}},
                         "per_set": {"exact_continuous": {"mean_return": 905.0}}}}  # fmt: skip
    (tmp_path / "carracing").mkdir(parents=True)
    (tmp_path / "carracing" / "action_set_pilot_900.json").write_text(json.dumps(pilot))
    run("double_dueling-continuous-s0", [950.0] * 100, [500.0] * 100)
    run("double_dueling-continuous-s1", [880.0] * 100, [500.0] * 100)
    run("randomized-double_dueling-continuous-s0", [900.0] * 100, [820.0] * 100, True)
    ctx = Context(results=tmp_path)
    cells = group_cells(discover(ctx, "carracing"))
    static, rand = goal900_sentences(ctx, cells)
    assert "static-colour target (900" in static and "915 [880, 950]" in static
    assert "per seed 950, 880" in static and "not settled" in static
    assert "only 2 of its 3 seeds" in static and "n = 2 seeds × 100 tracks" in static
    # above 800 with its whole interval, but on 1 seed: the goal counts 3
    assert "random-colour target (800" in rand and "820 [820, 820]" in rand
    assert ": above it so far; only 1 of its 3 seeds is done" in rand
    assert "30 of its 200 test episodes end before the 1000-frame limit" in static
    assert "scores 880 [860, 900] through `race8` and 905 with the exact continuous" in static
    assert "scripted driver" not in rand
    assert "resumed" not in rand and "left out" not in rand

    # A second random-colour seed stopped at 10 of 40 steps and tested (left out, its own
    # score named); the first was resumed once from its committed weights (named).
    run("randomized-double_dueling-continuous-s1", [700.0] * 100, [600.0] * 100, True)
    d = tmp_path / "carracing" / "part1_900" / "randomized-double_dueling-continuous-s1"
    meta = json.loads((d / "config.json").read_text())
    (d / "config.json").write_text(json.dumps(meta | {"completed": False, "total_steps": 40}))
    d0 = tmp_path / "carracing" / "part1_900" / "randomized-double_dueling-continuous-s0"
    meta = json.loads((d0 / "config.json").read_text())
    resume = {"step": 7, "replay": "refilled", "from": "model.pt"}
    (d0 / "config.json").write_text(json.dumps(meta | {"resumes": [resume]}))
    cells = group_cells(discover(ctx, "carracing"))
    rand = goal900_sentences(ctx, cells)[1]
    assert "820 [820, 820]" in rand and "per seed 820" in rand and ": above it so far" in rand
    assert "; seed 0 interrupted and continued at 7 (from its saved weights, fresh" in rand
    assert "; seed 1, stopped at 10 of 40 steps, is left out (it scores 600 [600, 600]" in rand
    # the conclusion's form: the same verdict, its caveats left to the section it points to
    short = goal900_sentences(ctx, cells, scale=False)[1]
    head = rand.split("; seed 0 interrupted")[0].replace("; per seed 820", "")
    assert short.startswith(head) and short.endswith(". (@sec-900)")
    assert "per seed" not in short
    assert "interrupted" not in short and "left out" not in short
    # the README's headline: the conclusion's two verdicts, a bullet each, above its table
    goals = readme_goals(ctx)
    static_short = goal900_sentences(ctx, cells, scale=False)[0]
    assert f"\n- {short.removesuffix(' (@sec-900)')}\n" in goals
    assert f"\n- {static_short.removesuffix(' (@sec-900)')}\n" in goals
    assert "@sec" not in goals and readme_table(ctx).startswith(goals)

    # The random-colour run stopped before its budget: its score is given as that, no verdict.
    d = tmp_path / "carracing" / "part1_900" / "randomized-double_dueling-continuous-s0"
    meta = json.loads((d / "config.json").read_text())
    (d / "config.json").write_text(json.dumps(meta | {"completed": False, "total_steps": 40}))
    cells = group_cells(discover(ctx, "carracing"))
    rand = goal900_sentences(ctx, cells)[1]
    assert "no run of `part1_900` trained with random colours has completed its budget" in rand
    assert "stopped at 10 of 40 steps, scores 820 [820, 820] on them (n = 1 seed" in rand
    assert "not the goal's measurement" in rand and "met" not in rand


def test_a_goal_verdict_at_the_edge_gives_the_low_end_to_one_decimal():
    """An interval whose low end rounds to the goal: 'met, narrowly' at or above it, else the
    straddle, each with the low end that the rounding hides."""
    verdict = goal900_verdict
    g = [[900.0] * 99 + [960.0]] * 3  # a resample's mean is 900 + 0.6 x (draws of the 960)
    est = estimate(g)
    # all three seeds draw no 960 with probability 0.366^3 = 0.049 > 0.025: the low end is 900
    assert est[1] == 900.0
    text = verdict("static", "X", g, est, 3)
    assert "X scores 901 [900, " in text  # the mean 900.6, its low end 900
    assert "(n = 3 seeds × 100 tracks; per seed 901, 901, 901): " in text
    assert text.endswith(": met, narrowly (the interval's low end is 900.0)")
    text = verdict("static", "X", g, (912.0, 899.6, 921.0), 5, n_planned=5)
    assert "scores 912 [900, 921]" in text
    assert text.endswith(": not settled (the interval straddles it: its low end is 899.6)")
    assert verdict("static", "X", g, (912.0, 901.0, 921.0), 3).endswith(": met")


def test_one_set_of_returns_has_one_interval_wherever_it_is_quoted():
    """The bootstrap's draws follow the data, not the caller: the README's cell and the goal's
    sentence quote the same interval for the same seeds, in any order; a salt (differences)
    draws anew."""
    rng = np.random.default_rng(0)
    g = [list(rng.normal(900, 30, 100)) for _ in range(5)]
    a = estimate(g)
    assert a == estimate(g[::-1]) == estimate([list(x) for x in g])
    assert a != estimate([g[0][1:]] + g[1:])  # other data, other draws
    d = boot_means(g)
    assert (d == boot_means(g[::-1])).all()
    assert not (d == boot_means(g, "salt")).all()


def test_the_900_goal_reads_an_adopted_recipe_once_it_has_a_tested_run(tmp_path):
    """An adopted lever's runs replace part1_900's in the static goal sentence once one is
    complete and tested, part1_900's score named after it; its stopped tested seed is left
    out; with 3 complete seeds whose interval is above 900 the goal is met."""
    import json

    def run(campaign, name, static, completed=True, lengths=None):
        env = {"name": "carracing", "continuous": True, "action_set": "race8"}
        meta = {"env": env, "dqn": {"double": True}, "seed": int(name[-1]),
                "total_steps": 10 if completed else 40, "completed": completed}  # fmt: skip
        d = car_run(tmp_path / "carracing" / campaign / name, meta)
        ev = {"static": {"returns": static, "lengths": lengths or [250] * len(static)},
              "randomized": {"returns": [100.0] * 100}, "policy": "best"}  # fmt: skip
        (d / "eval_200.json").write_text(json.dumps(ev))

    run("part1_900", "double-continuous-s0", [880.0] * 100)
    run("part1_900", "double-continuous-s1", [880.0] * 100)
    ctx = Context(results=tmp_path)  # its lap analysis of the 900 recipe: none
    adopted = {"static": {"campaign": "levers", "prefix": "skip=1-double-continuous-s",
                          "lever": "`skip`", "lap_analysis": "lap_skip.json",
                          "basis": "its seed 0's validation and test scores",
                          "more_seeds": ADOPTED["static"]["more_seeds"]}}  # fmt: skip

    def static_sentence() -> str:
        cells = group_cells(discover(ctx, "carracing"))
        return goal900_sentences(ctx, cells, adopted=adopted)[0]

    # no run of the adopted recipe yet: part1_900's sentence
    assert "`part1_900` trained without random colours scores 880 [880, 880]" in static_sentence()
    run("levers", "skip=1-double-continuous-s1", [990.0] * 100, completed=False)
    text = static_sentence()
    assert "`part1_900` trained without random colours scores 880" in text
    # ... and after it the adopted recipe's stopped, tested seed (10 of 40 steps), labelled so
    assert ("; the adopted `skip` recipe (`levers`), no seed complete yet, scores as stopped: "
            "seed 1 (stopped at 25%) 990 [990, 990] (n = 100 tracks).") in text  # fmt: skip
    cells = group_cells(discover(ctx, "carracing"))
    short = goal900_sentences(ctx, cells, scale=False, adopted=adopted)[0]
    assert "seed 1 (stopped at 25%) 990 [990, 990]" in short and "per seed" not in short

    # one complete tested seed (20 of its 100 episodes end early), a lap analysis of it
    run("levers", "skip=1-double-continuous-s0", [950.0] * 100, lengths=[200] * 20 + [250] * 80)
    ep = {"kind": "finished", "return": 950.0}
    lap = {"runs": [{"run": "levers/skip=1-double-continuous-s0",
                     "episodes": [ep] * 3 + [ep | {"kind": "left tiles"}] * 2}]}  # fmt: skip
    (tmp_path / "carracing" / "lap_skip.json").write_text(json.dumps(lap))
    text = static_sentence()
    assert "the recipe with the `skip` lever (`levers`, adopted on its seed 0's" in text
    assert "scores 950 [950, 950] (n = 1 seed × 100 tracks; per seed 950): above it so far" in text
    assert "only 1 of its 3 seeds is done" in text
    assert "; seed 1, stopped at 10 of 40 steps, is left out (it scores 990 [990, 990]" in text
    assert "; `part1_900` scores 880 [880, 880] (n = 2 seeds × 100 tracks)." in text
    assert " 20 of its 100 test episodes end before the 1000-frame limit" in text
    assert ("the 5 test episodes of the adopted recipe's seed 0: 3 finished with every "
            "tile, 2 left tiles behind, 0 never came round in time.") in text  # fmt: skip
    assert "no seed complete yet" not in text
    # the conclusion's form: the recipe by its lever, its score and verdict, no caveats
    cells = group_cells(discover(ctx, "carracing"))
    short = goal900_sentences(ctx, cells, scale=False, adopted=adopted)[0]
    assert short == ("Our static-colour target (900 on 100 unseen static-colour tracks): the "
                     "`skip` recipe (`levers`) scores 950 [950, 950] (n = 1 seed × 100 tracks): "
                     "above it so far; only 1 of its 3 seeds is done. (@sec-900)")  # fmt: skip

    # three complete seeds, every resample above 900: met
    d = tmp_path / "carracing" / "levers" / "skip=1-double-continuous-s1"
    meta = json.loads((d / "config.json").read_text())
    (d / "config.json").write_text(json.dumps(meta | {"completed": True, "total_steps": 10}))
    run("levers", "skip=1-double-continuous-s2", [930.0] * 100)
    text = static_sentence()
    assert "scores 957 [930, 990] (n = 3 seeds × 100 tracks; per seed 950, 990, 930): met" in text
    assert "seeds is done" not in text and "seeds are done" not in text
    assert "left out" not in text

    # the campaign's spec plans 5 seeds of the recipe (the count fixed in advance): 3 done with
    # the whole interval above 900 is not yet met, it waits for all 5
    spec = tmp_path / "experiments" / "levers.toml"
    spec.parent.mkdir()
    spec.write_text(
        'name = "levers"\nenv = "carracing"\nsteps = 10\nmethods = ["double"]\n'
        'seeds = [0, 1, 2, 3, 4]\nmain_modes = ["continuous"]\n'
        '[modes.continuous]\ncontinuous = true\naction_set = "race8"\n'
        '[[vary]]\nfactor = "skip"\nlabels = ["1"]\n'
        "env_settings = { tile_skip_stop = [true] }\nseeds = [0, 1, 2, 3, 4]\n"
    )
    ctx = replace(ctx, experiments=tmp_path / "experiments")
    assert spec_seeds(ctx, spec, "skip=1-double-continuous-s") == 5
    assert spec_seeds(ctx, spec, "double-continuous-s") == 5
    assert spec_seeds(ctx, tmp_path / "none.toml", "skip=1-double-continuous-s") == 0
    # a closed seed (stopped for good) can never complete: it does not count, its stand-in does
    closed = tmp_path / "closed.toml"
    closed.write_text(
        spec.read_text().replace('name = "levers"', 'name = "closedcamp"')
        + '[closed]\n"double-continuous-s0" = "checkpoint lost"\n'
    )
    assert spec_seeds(ctx, closed, "double-continuous-s") == 4
    assert spec_seeds(ctx, closed, "double-continuous-s", closed=True) == 5
    assert spec_seeds(ctx, closed, "skip=1-double-continuous-s") == 5
    text = static_sentence()
    assert "(n = 3 seeds × 100 tracks; per seed 950, 990, 930): above it so far" in text
    assert "; only 3 of its 5 planned seeds are done" in text and ": met" not in text
    assert (
        "planned seeds are done (raised from 3 when seeds 0-2 left it open, before seeds 3" in text
    )
    run("levers", "skip=1-double-continuous-s3", [940.0] * 100)
    run("levers", "skip=1-double-continuous-s4", [960.0] * 100)
    text = static_sentence()
    assert "(n = 5 seeds × 100 tracks; per seed 950, 990, 930, 940, 960): met; 5 seeds, " in text
    assert "; 5 seeds, raised from 3 when seeds 0-2 left it open, before seeds 3 and 4" in text
    assert "planned seeds" not in text


def test_rgb_runs_are_their_own_cell_and_say_so(tmp_path):
    """Two runs of one campaign, method and mode, both with random colours, one from gray
    frames and one from RGB (grayscale false): two cells, the RGB one labelled."""
    for name, gray in (("a-s0", None), ("b-s0", False)):
        env = {"name": "carracing", "continuous": True, "action_set": "race8", "randomize": True}
        if gray is not None:
            env["grayscale"] = gray
        meta = {"env": env, "dqn": {"double": True, "dueling": False}, "seed": 0,
                "total_steps": 10, "completed": True}  # fmt: skip
        car_run(tmp_path / "carracing" / "camp" / name, meta)
    ctx = Context(results=tmp_path)
    cells = group_cells(discover(ctx, "carracing"))
    assert sorted(cells) == [
        "Double DQN, continuous (race8), random colours [camp]",
        "Double DQN, continuous (race8), random colours, RGB frames [camp]",
    ]


STUDY_SPEC_TEXT = """
name = "tinystudy"
env = "carracing"
steps = 10
methods = ["double_dueling"]
seeds = [0, 1]
[dqn]
gamma = 0.99
[modes.discrete]
continuous = false
[test]
per_kind = [2]
[[vary]]
factor = "gamma"
dqn = { gamma = [0.9, 0.95] }
"""


def tinystudy_run(root: Path, name: str, value: float) -> None:
    """A finished run of STUDY_SPEC_TEXT's campaign: ``value`` on each of its 2 + 2 test
    tracks, validation 0 then 100 (area 500 over its 10 steps)."""
    meta = {"env": {"name": "carracing", "continuous": False}, "seed": int(name[-1]),
            "dqn": {"double": True, "dueling": True}, "total_steps": 10, "steps_done": 10,
            "completed": True}  # fmt: skip
    ev = {"static": {"returns": [value] * 2}, "randomized": {"returns": [value] * 2},
          "returns": [value] * 4}  # fmt: skip
    car_run(root / "carracing" / "tinystudy" / name, meta, {"eval_4.json": ev},
            text={"validation.csv": "steps,mean\n0,0\n10,100\n"})  # fmt: skip


def test_study_section_reads_the_spec_and_its_runs(tmp_path):

    # Baseline seeds: all 500 / all 600 (mean 550); gamma=0.9: all 100 / all 200 (lower, its
    # CI over seeds [100, 200] lies below the baseline's [500, 600]); gamma=0.95: one seed of
    # all 560 (+10): with one seed it is listed, not compared.
    spec = tmp_path / "tinystudy.toml"
    spec.write_text(STUDY_SPEC_TEXT)

    def run(name, value):
        tinystudy_run(tmp_path, name, value)

    run("double_dueling-discrete-s0", 500.0)
    run("double_dueling-discrete-s1", 600.0)
    run("gamma=0.9-double_dueling-discrete-s0", 100.0)
    run("gamma=0.9-double_dueling-discrete-s1", 200.0)
    run("gamma=0.95-double_dueling-discrete-s0", 560.0)
    d = study_spec_data(Context(results=tmp_path, report=tmp_path), spec)
    rows = d["table"]["rows"]
    assert rows[0][:4] == ["(baseline)", "all at the baseline's value", "2", "550 [500, 600]"]
    assert rows[1][:4] == ["gamma", "0.9", "2 of 2", "150 [100, 200]"]
    assert rows[2][:4] == ["gamma", "0.95", "1 of 2", "560 [560, 560]"]
    assert "3 of its 4 runs are done" in d["text"][0]
    assert "gamma = 0.9 scores lower than the baseline" in d["text"][1]
    # one seed of gamma = 0.95: listed with its difference, no verdict
    assert d["text"][2].startswith("With one seed done, not compared yet")
    assert "gamma = 0.95 (+10)" in d["text"][2]
    assert d["figure"] == {"file": "figures/report_study.png", "missing": None}
    assert (tmp_path / "figures" / "report_study.png").is_file()


def test_training_length_is_read_off_the_baseline_validation_curves(tmp_path):
    """Budget 100 steps, validation every 20: the fifths are 20..100. Seed 0 validates 0, 100,
    200, 300, 400 there, seed 1 100, 200, 300, 400, 600: means 50, 150, 250, 350, 500; from 60
    to 100 steps seed 0 gains 400 - 200 = +200, seed 1 600 - 300 = +300 (mean +250). A seed
    with a validation missing near a fifth (here none near 60) is left out."""
    curves = {"s0": [0, 100, 200, 300, 400], "s1": [100, 200, 300, 400, 600]}
    dirs = []
    for name, ys in curves.items():
        d = tmp_path / name
        d.mkdir()
        rows = [f"{s + 1},{y}" for s, y in zip((20, 40, 60, 80, 100), ys, strict=True)]
        (d / "validation.csv").write_text("steps,mean\n" + "\n".join(rows) + "\n")
        dirs.append(d)
    gap = tmp_path / "gap"
    gap.mkdir()
    (gap / "validation.csv").write_text("steps,mean\n20,0\n40,0\n80,0\n100,0\n")
    text = training_length_text([*dirs, gap], 100, 20, 5)
    assert "(2 seeds, 5 validation tracks each time" in text
    assert "is 50 at 20, 150 at 40, 250 at 60, 350 at 80, 500 at 100 agent steps" in text
    assert "(60 to 100 steps) it changed by +200, +300 per seed (mean +250)" in text


def test_conclusion_says_which_planned_runs_are_still_to_come(tmp_path):
    """A spec of 2 runs with one trained and evaluated: '1 of 2 runs done'; both done: none."""
    import json

    spec = tmp_path / "tiny.toml"
    spec.write_text('name = "tiny"\nenv = "CartPole-v1"\nsteps = 10\nmethods = ["dqn"]\n'
                    "seeds = [0, 1]\n[modes.plain]\n")  # fmt: skip
    ctx = Context(results=tmp_path / "results")

    def finish(seed):
        d = tmp_path / "results" / "CartPole-v1" / "tiny" / f"dqn-plain-s{seed}"
        d.mkdir(parents=True)
        (d / "config.json").write_text(json.dumps({"completed": True, "steps_done": 10}))
        (d / "eval.json").write_text("{}")

    finish(0)
    assert pending_text(ctx, [spec]) == "Runs still to come: `tiny.toml`: 1 of 2 runs done."
    finish(1)
    assert pending_text(ctx, [spec]).startswith("Every run that the campaign specs")


def test_budget_text_labels_inexact_resumes():
    root = Context().results / "carracing"
    eps = [{"steps": 1000, "frames": 4000, "length": 50, "return": 1.0}]

    def run(**meta):
        return Run(root / "x", "carracing", {"total_steps": 1000, **meta}, eps)

    assert budget_txt(run(completed=True)) == "1,000 (complete)"
    exact = run(completed=True, resumes=[{"step": 300, "replay": "restored"}])
    assert budget_txt(exact) == "1,000 (complete)"  # an exact resume: no label
    both = run(completed=True, resumes=[{"step": 300, "replay": "restored"},
                                        {"step": 8915, "replay": "refilled"},
                                        {"step": 0, "replay": "restart"}])  # fmt: skip
    assert budget_txt(both) == (
        "1,000 (complete; interrupted and continued at 8,915 (with an empty replay memory), "
        "at 0 (from step 0))"
    )
    cloned = run(completed=True, resumes=[{"step": 600, "replay": "refilled", "from": "model.pt",
                                           "frames": 2400}])  # fmt: skip
    assert budget_txt(cloned) == (
        "1,000 (complete; interrupted and continued at 600 (from its saved weights, fresh "
        "optimizer and replay memory))"
    )
    stopped = run(total_steps=4000, completed=False, resumes=[{"step": 500, "replay": "refilled"}])
    assert budget_txt(stopped) == (
        "1,000 of 4,000: stopped at 25% (interrupted and continued at 500 (with an empty replay "
        "memory))"
    )
    # a snapshot commit_finished took while the run trained on says so, not "stopped"
    snap = run(total_steps=4000, completed=False, stop_reason=build_report_snapshot_reason())
    assert budget_txt(snap) == "1,000 of 4,000: at 25%, still training"
    # a cell of seeds: the completed seed's inexact resume is named, the exact one is not
    seeds = [run(completed=True, seed=0, resumes=[{"step": 33275, "replay": "refilled"}]),
             run(completed=True, seed=1, resumes=[{"step": 300, "replay": "restored"}]),
             run(total_steps=4000, completed=False, seed=2)]  # fmt: skip
    assert seeds_budget_txt(seeds) == (
        "2 of 3 complete; seed 0: interrupted and continued at 33,275 (with an empty replay "
        "memory); "
        "seed 2: 1,000 of 4,000: stopped at 25%"
    )


def test_mode_scale_sentence_quotes_the_pilot_and_the_best_cell_of_each_mode():
    ctx = Context()
    runs = [r for r in discover(ctx, "carracing") if not is_study(r)]
    cells = group_cells(runs)
    text = mode_scale_sentence(ctx, cells)
    pilot = load(ctx.results / "carracing" / "action_set_pilot.json")
    if pilot is None or not text:
        pytest.skip("no pilot or no completed part1 run in this checkout")
    shared = pilot["summary"]["shared"]
    assert f"{round(shared['discrete']['mean_return']):,} [" in text
    # the discrete mode's best cell: the highest mean over seeds of the 50 static tracks
    means = []
    for members in cells.values():
        r = members[0]
        if r.campaign == "part1" and not r.env.get("continuous") and not r.env.get("randomize"):
            done = [m for m in members if m.completed]
            groups = eval_groups(done, "large", "best", "static")
            if groups:
                means.append(sum(sum(g) / len(g) for g in groups) / len(groups))
    assert f" score {round(max(means)):,} [" in text.split("the best learned settings")[1]


def test_the_report_fits_the_page_limit_once_every_planned_run_is_in():
    """scripts/report_pages_full.py fills a temporary copy's results/ with stand-ins for every
    run the Part I specs plan (copies of finished runs) and builds the report there: the
    finished campaigns must fit the brief's 15 pages too, not only today's runs."""
    import os
    import subprocess

    # its stand-ins are copies of other runs: the prose's claims need not hold for them
    env = {**os.environ, "REPORT_CHECKS": "warn"}
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "report_pages_full.py")],
                         capture_output=True, text=True, timeout=600, env=env)  # fmt: skip
    assert out.returncode == 0, out.stdout + out.stderr[-2000:]
    assert "limit 15" in out.stdout


def test_committed_mode_reads_the_runs_as_git_has_them(tmp_path):
    """--committed: a run dir's committed (or staged) files, never the work tree's newer ones
    (a committed partial run training on here), and no file git does not track."""
    import subprocess

    def git(*args):
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    run = tmp_path / "results" / "carracing" / "r"
    run.mkdir(parents=True)
    (run / "config.json").write_text('{"steps_done": 100}')
    git("init", "-q")
    git("add", "results")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "run")
    (run / "config.json").write_text('{"steps_done": 900}')  # training on, not committed
    (run / "episodes.csv").write_text("episode\n")  # not in git
    plain = Context(root=tmp_path)
    committed = plain.committed()
    assert committed.snapshot == tmp_path / "build" / "committed" and committed.committed_only
    got = committed.results / "carracing" / "r"
    assert got != run and (got / "config.json").read_text() == '{"steps_done": 100}'
    assert not (got / "episodes.csv").exists()
    assert plain.results == tmp_path / "results" and not plain.committed_only


def test_random_colour_table_rows_follow_the_eval_files():
    """Each row of the random-colour table: the means are the seeds' mean of the per-seed means
    of the eval file's returns of that kind, and the verdict follows the CI's sign."""
    import json

    runs = [r for r in discover(Context(), "carracing") if not is_study(r)]
    cells = group_cells(runs)
    table = randomized_data(cells)["table"]
    pairs = randomized_pairs(cells)
    if table is None:
        pytest.skip("no random-colour training with a standard-colour twin in this checkout")

    def mean_of(members, kind):
        seeds = []
        for m in members:
            f = m.path / "eval_100.json"
            if f.exists():
                r = json.loads(f.read_text())[kind]["returns"]
                seeds.append(sum(r) / len(r))
        return sum(seeds) / len(seeds) if seeds else None

    checked = 0
    for rnd, std, _ in pairs:
        ra, rb = cells[rnd][0], cells[std][0]
        name = (f"{METHOD_NAMES[ra.method]}, {control_of(ra)} "
                f"[{ra.campaign or '–'} / {rb.campaign or '–'}]")  # fmt: skip
        for row in table["rows"]:
            if row[0] != name or row[1] != "larger test set":
                continue
            kind = "randomized" if row[2] == "random" else "static"
            a, b = mean_of(cells[rnd], kind), mean_of(cells[std], kind)
            if a is None or b is None:  # that pair's larger test set is not eval_100.json
                continue
            assert row[4] == fmt(a) and row[5] == fmt(b)
            lo, hi = (float(x.replace("−", "-")) for x in row[6].split("[")[1][:-1].split(", "))
            assert row[7] == ("random higher" if lo > 0 else "random lower" if hi < 0
                              else "not told apart")  # fmt: skip
            checked += 1
    assert checked, "no row was checked against its eval files"


def test_bench_table_puts_the_systems_side_by_side_per_renderer_and_threads(tmp_path):
    """One row per (renderer, threads), same-track and other runs pooled, each system's run
    count, median and range; a system without runs in a row shows dashes."""
    import json

    res = tmp_path / "bench" / "results"
    res.mkdir(parents=True)
    recs = [{"system": "dqnlib", "renderer": "fast", "threads": 1, "frames_per_s": f, **same}
            for f, same in ((300.0, {}), (100.0, {"same_tracks": True}), (200.0, {}))]  # fmt: skip
    recs.append({"system": "sb3", "renderer": "fast", "threads": 1, "frames_per_s": 120.0})
    recs.append({"system": "dqnlib", "renderer": "stock", "threads": 2, "frames_per_s": 50.5})
    (res / "train_throughput_x.json").write_text(json.dumps({"records": [{"args": {}}, *recs]}))
    d = bench_data(Context(root=tmp_path))
    assert d["header"] == ["renderer", "threads", "dqnlib: runs", "median env frames/s", "range",
                           "sb3: runs", "median env frames/s", "range"]  # fmt: skip
    assert d["rows"] == [
        ["fast", "1", "3", "200", "100–300", "1", "120", "120–120"],
        ["stock", "2", "1", "50", "50–50", "–", "–", "–"],
    ]
    assert "1 result files)." in d["text"]
    assert "(dqnlib vs sb3): fast renderer, 1 thread: 200 vs 120; stock renderer, 2 threads: " \
        "50 vs – (" in d["text"]  # fmt: skip


def test_readme_run_times_come_from_the_timing_records():
    rec = {"returncode": 0, "cores": 2, "commit": "abcdef123456", "date": "2026-12-19"}
    records = [
        rec | {"job": "main", "wall_s": 95.0, "cpu_s": 70.0, "other_cores": 0.05},
        rec | {"job": "main", "wall_s": 80.4, "cpu_s": 74.6, "other_cores": 0.1},  # latest idle
        rec | {"job": "main", "wall_s": 400.0, "cpu_s": 80.0, "other_cores": 1.9},
        rec
        | {
            "job": "tests",
            "wall_s": 430.0,
            "cpu_s": 500.0,
            "other_cores": 0.0,
            "passed": 450,
            "pytest_s": 289.1,
        },  # fmt: skip
        rec | {"job": "tests", "wall_s": 10.0, "returncode": 1, "other_cores": 0.0},  # failed
    ]
    text = run_times_text(records)
    assert "`python scripts/run_notebooks.py`" in text
    assert "1 min 20 s on an idle machine (CPU time 1 min 15 s; 2026-12-19, commit abcdef1)" in text
    assert "; 6 min 40 s while other processes kept 1.9 of the 2 cores busy" in text
    assert ", 450 tests incl." in text
    assert "pytest took 4 min 49 s on an idle machine, 7 min 10 s with the setup" in text
    assert "while" not in text.split("**Tests**")[1]  # no busy timing of the tests
    # a newer green run beside other work with more tests: its count heads the line, and the
    # older idle timing names its own
    busy = rec | {"job": "tests", "wall_s": 2760.0, "cpu_s": 450.0, "other_cores": 1.8,
                  "passed": 452, "pytest_s": 1600.0, "commit": "0123456789ab"}  # fmt: skip
    text = run_times_text(records + [busy])
    assert ", 452 tests incl." in text and ", 450 tests incl." not in text
    assert "7 min 10 s with the setup (450 tests, 2026-12-19, commit abcdef1)" in text
    assert (
        "the whole run 46 min while other processes kept 1.8 of the 2 cores busy "
        "(2026-12-19, commit 0123456)." in text
    )
    empty = run_times_text([])
    assert empty.count("not timed yet.") == 2


def test_readme_commands_bench_reads_pytests_summary_line():
    import importlib.util

    spec = importlib.util.spec_from_file_location("rc", ROOT / "bench" / "readme_commands.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = "x\n==== 2 failed, 441 passed, 3 warnings in 301.50s (0:05:01) ====\n"
    assert mod.parse_pytest(out) == {"passed": 441, "pytest_s": 301.5}
    assert mod.parse_pytest("no summary") is None
    assert mod.shown(["/x/.venv/bin/python", "scripts/a.py", "-k"]) == [
        "python",
        "scripts/a.py",
        "-k",
    ]


def test_study_text_counts_the_comparisons_that_exclude_0_by_chance(tmp_path):
    """Two values compared with the baseline (gamma 0.9: lower, CI below; gamma 0.95: seeds
    540 and 560 against 500 and 600, CI around 0): 2 comparisons at 95 % each, so about
    2 / 20 = 0.1 would exclude 0 by chance, and the one lower value is a lead."""
    (tmp_path / "tinystudy.toml").write_text(STUDY_SPEC_TEXT)

    def run(name, value):
        tinystudy_run(tmp_path, name, value)

    for name, value in [("", 500.0), ("", 600.0), ("gamma=0.9-", 100.0), ("gamma=0.9-", 200.0),
                        ("gamma=0.95-", 540.0), ("gamma=0.95-", 560.0)]:  # fmt: skip
        seed = int(value // 100) % 2 if name != "gamma=0.95-" else int(value == 560.0)
        run(f"{name}double_dueling-discrete-s{seed}", value)
    ctx = Context(results=tmp_path, report=tmp_path)
    text = study_spec_data(ctx, tmp_path / "tinystudy.toml")["text"]
    assert "gamma = 0.9 scores lower than the baseline" in text[1]
    assert text[2] == ("These are 2 comparisons with the baseline, each at 95 %: about 0.1 of "
                       "them would exclude 0 by chance alone, so the one above is a lead "
                       "for more seeds, not a finding.")  # fmt: skip
    assert "gamma = 0.95 (+0" in text[3]


LEVERS_SPEC_TEXT = """
name = "tinylevers"
env = "carracing"
baseline = "tinybase"
steps = 10
methods = ["double"]
seeds = [0, 1]
[dqn]
gamma = 0.99
[modes.continuous]
continuous = true
[test]
per_kind = [2]
[[vary]]
factor = "dropout"
dqn = { dropout = [0.1] }
seeds = [0, 1]
[[vary]]
factor = "n_step"
dqn = { n_step = [3, 5] }
seeds = [0]
[[vary]]
factor = "batch_size"
dqn = { batch_size = [16] }
seeds = [0, 1]
[[vary]]
factor = "lr_decay"
labels = ["small"]
seeds = [0, 1]
[vary.dqn]
lr_end = [1e-5]
lr_decay_steps = [10]
"""


def test_lever_status_compares_a_tested_lever_with_the_recipe_and_labels_the_rest(tmp_path):
    """The recipe's two seeds score 500 and 600 on every static test track; dropout=0.1's two
    seeds, 800 and 700 on each, pooled: higher (750 vs 550; the difference's CI, resampling
    both sides' seeds, lies in [100, 300]). n_step=3 stopped at 4 of its 10 steps, untested:
    labelled stopped at 40 %; n_step=5 stopped at 5 and was tested (300 on each track): its
    numbers, labelled stopped.
    batch_size=16 finished without its test, resumed once from model.pt (named). lr_decay
    has no run: its two seeds planned, not started, in one entry."""
    spec = tmp_path / "tinylevers.toml"
    spec.write_text(LEVERS_SPEC_TEXT)

    def run(campaign, name, value, steps=10, resumes=()):
        meta = {"env": {"name": "carracing", "continuous": True}, "seed": int(name[-1]),
                "dqn": {"double": True, "dueling": False}, "total_steps": 10,
                "steps_done": steps, "completed": steps == 10,
                "resumes": list(resumes)}  # fmt: skip
        ev = {"static": {"returns": [value] * 2}, "randomized": {"returns": [value] * 2}}
        evals = {"eval_200.json": ev} if value is not None else {}
        head = ONE_EPISODE.splitlines()[0]
        log = f"{head}\n0,{steps},{4 * steps},1.0,1,0.1,1.0\n"
        d = car_run(tmp_path / "carracing" / campaign / name, meta, evals)
        (d / "episodes.csv").write_text(log)

    run("tinybase", "double-continuous-s0", 500.0)
    run("tinybase", "double-continuous-s1", 600.0)
    run("tinylevers", "dropout=0.1-double-continuous-s0", 800.0)
    run("tinylevers", "dropout=0.1-double-continuous-s1", 700.0, resumes=[{"step": 2,
        "replay": "refilled", "from": "model.pt"}])  # fmt: skip
    run("tinylevers", "n_step=3-double-continuous-s0", None, steps=4)
    run("tinylevers", "n_step=5-double-continuous-s0", 300.0, steps=5)  # closed, then tested
    lost = {"step": 3, "replay": "refilled", "from": "model.pt"}  # its checkpoint was gone
    run("tinylevers", "batch_size=16-double-continuous-s0", None, resumes=[lost])
    run("tinylevers", "batch_size=16-double-continuous-s1", None, steps=4)  # named by its seed
    ctx = Context(results=tmp_path)
    base = [r for r in discover(ctx, "carracing") if r.campaign == "tinybase"]
    assert len(base) == 2
    levers = lever_runs_txt(ctx, base, spec)
    assert set(levers) == {"dropout", "n_step", "batch_size", "lr_decay"}
    drop = levers["dropout"]  # its two seeds pooled in one comparison, s1's resume named
    assert drop.startswith(
        "`tinylevers`: `dropout=0.1-double-continuous-s0`, `-s1` scores higher than the recipe"
    )
    assert "750 vs 550" in drop and "n = 2 seeds \u00d7 2 tracks vs n = 2 seeds" in drop
    assert drop.endswith("tracks) (s1 interrupted at 2)")
    assert levers["n_step"].startswith(
        "`tinylevers`: `n_step=3-double-continuous-s0` stopped at 40%, not tested; "
    )
    assert levers["n_step"].endswith(
        "; `n_step=5-double-continuous-s0` (5 of 10: stopped at 50%, tested as it stopped) "
        "scores lower than the recipe on the 100 static test tracks: 300 vs 550 (difference "
        "\u2212250, 95 % CI [\u2212300, \u2212200]; n = 1 seed \u00d7 2 tracks vs n = 2 seeds "
        "\u00d7 2 tracks)"
    )
    assert levers["batch_size"] == (
        "`tinylevers`: `batch_size=16-double-continuous-s0` trained, not tested yet "
        "(interrupted at 3); `-s1` stopped at 40%, not tested"
    )
    assert levers["lr_decay"] == (  # its two seeds in one entry
        "`tinylevers`: `lr_decay=small-double-continuous-s0`, `-s1` planned, not started"
    )
    # lever runs are never pooled with the main runs of their method and mode
    assert all(is_study(r) for r in discover(ctx, "carracing")
               if r.campaign == "tinylevers")  # fmt: skip


def build_report_snapshot_reason() -> str:
    sys.path.insert(0, str(ROOT / "scripts"))
    from commit_finished import SNAPSHOT_REASON

    return SNAPSHOT_REASON


def test_the_levers_figure_draws_each_lever_run_against_the_recipes_seeds(tmp_path):
    import json

    # The recipe's two completed static seeds validate at frames 100 and 200 (means 0 and
    # 100, 100 and 300): at frame 200 their mean is 200, the band 100-300. A randomized seed
    # and a stopped one are not the recipe's curve. One lever run stopped at 50 % of its budget.
    def run(camp, name, rows, completed=True, randomize=False, steps=20):
        meta = {"env": {"name": "carracing", "continuous": True, "randomize": randomize},
                "seed": 0, "dqn": {"double": True}, "total_steps": 20, "steps_done": steps,
                "completed": completed}  # fmt: skip
        val = "steps,frames,mean\n" + "".join(f"{f // 4},{f},{m}\n" for f, m in rows)
        car_run(tmp_path / "carracing" / camp / name, meta, text={"validation.csv": val})

    run("part1_900", "double-continuous-s0", [(100, 0), (200, 100)])
    run("part1_900", "double-continuous-s1", [(100, 100), (200, 300)])
    run("part1_900", "randomized-double-continuous-s0", [(100, 900), (200, 900)], randomize=True)
    run("part1_900", "double-continuous-s2", [(100, 900)], completed=False, steps=10)
    ctx = Context(results=tmp_path)
    assert levers900_curves(discover(ctx, "carracing")) is None  # no lever
    # episodes.csv's last row (ONE_EPISODE: 10 steps) of a 20-step budget: stopped at 50 %
    run("part1_900_levers", "tile_skip=true-double-continuous-s0", [(100, 50), (200, 400)],
        completed=False, steps=10)  # fmt: skip
    data = levers900_curves(discover(ctx, "carracing"))
    rec = data["recipe"]
    assert rec["n"] == 2 and rec["x"][0] == 100 and rec["x"][-1] == 200
    assert (rec["mean"][-1], rec["min"][-1], rec["max"][-1]) == (200, 100, 300)
    assert rec["mean"][0] == 50
    (lever,) = data["levers"]
    assert lever["label"] == "tile_skip=true-s0 (stopped at 50%)" and lever["stopped"]
    assert list(lever["y"]) == [50, 400]
    cfg = tmp_path / "carracing/part1_900_levers/tile_skip=true-double-continuous-s0/config.json"
    meta = json.loads(cfg.read_text())
    cfg.write_text(json.dumps({**meta, "stop_reason": build_report_snapshot_reason()}))
    (lever,) = levers900_curves(discover(ctx, "carracing"))["levers"]
    assert lever["label"] == "tile_skip=true-s0 (training at 50%)" and lever["stopped"]
    fig_ctx = replace(ctx, figures=tmp_path / "fig")
    assert fig_levers900(fig_ctx, discover(ctx, "carracing")) is not None
    assert (tmp_path / "fig" / "report_carracing_levers.png").is_file()


def test_the_rgb_lever_row_compares_with_the_gray_recipe_and_splits_by_contrast(tmp_path):
    """The lever table's RGB row: a stopped, tested RGB seed against part1_900's complete
    random-colour seed on the random-colour test tracks (labelled a stopped run's), the seeds
    not started, and the low-contrast split read from colour_contrast_900.json."""
    import json

    def run(campaign, name, rets, completed, gray=None):
        env = {"name": "carracing", "continuous": True, "action_set": "race8", "randomize": True}
        if gray is not None:
            env["grayscale"] = gray
        resumes = [{"step": 5, "replay": "refilled", "from": "model.pt"}]
        meta = {"env": env, "dqn": {"double": True}, "seed": int(name[-1]), "resumes": resumes,
                "total_steps": 10 if completed else 40, "completed": completed}  # fmt: skip
        ev = {"static": {"returns": [0.0] * 100}, "randomized": {"returns": rets}}
        car_run(tmp_path / "carracing" / campaign / name, meta, {"eval_200.json": ev})

    run("part1_900", "randomized-double-continuous-s1", [700.0] * 100, True)
    run("part1_900_rgb", "double-continuous-s0", [800.0] * 100, False, gray=False)
    ctx = Context(results=tmp_path)
    car = discover(ctx, "carracing")
    text = rgb_lever_txt(ctx, car)
    head = ("`part1_900_rgb`: `double-continuous-s0` (stopped at 25%, 1 interruption, "
            "tested as it stopped) scores higher than the gray recipe on the 100 random-colour "
            "test tracks: 800 vs 700 (difference 100")  # fmt: skip
    assert text.startswith(head)
    from dqnlib.campaign import parse_spec

    runs = parse_spec(ctx.spec(CAMPAIGNS["rgb"]), results=tmp_path).runs  # the spec's plan
    rest = [f"`{r.name}`" for r in runs if r.name.startswith("double-") and r.seed != 0]
    assert len(rest) >= 2 and text.endswith(f"; {', '.join(rest)} planned, not started")
    assert "gray levels" not in text  # no contrast file yet
    cc = {"tracks": 100, "low_contrast_tracks": 20, "low_contrast_below": 12.0,
          "runs": {"part1_900_rgb/double-continuous-s0": {"mean_low_contrast": 690.0,
                                                          "mean_rest": 827.5},
                   "part1_900/randomized-double-continuous-s1": {"mean_low_contrast": 260.0,
                                                                 "mean_rest": 810.0}}}  # fmt: skip
    (tmp_path / "carracing" / "colour_contrast_900.json").write_text(json.dumps(cc))
    text = rgb_lever_txt(ctx, car)
    assert (
        "; on the 20 tracks whose road lies within 12 gray levels of the field "
        "(`experiments/colour_contrast.py`) 690 vs 260, on the other 80 828 vs 810;"
    ) in text

    # a lever on the RGB recipe (the spec's tile_skip, seed 0 tested) is not the RGB row's:
    # it is compared with the RGB recipe's completed seed on the random-colour tracks
    run("part1_900_rgb", "double-continuous-s1", [850.0] * 100, True, gray=False)
    run("part1_900_rgb", "tile_skip=true-double-continuous-s0", [900.0] * 100, True, gray=False)
    car = discover(ctx, "carracing")
    assert "tile_skip" not in rgb_lever_txt(ctx, car)
    base = [r for r in car if r.campaign == "part1_900_rgb" and r.completed]
    base = [r for r in base if r.path.name == "double-continuous-s1"]
    levers = lever_runs_txt(ctx, base, ctx.spec(CAMPAIGNS["rgb"]), "randomized", "the RGB recipe")
    assert set(levers) == {"tile_skip"}
    assert levers["tile_skip"].startswith(
        "`part1_900_rgb`: `tile_skip=true-double-continuous-s0` scores higher than the RGB "
        "recipe on the 100 random-colour test tracks: 900 vs 850 (difference 50"
    )
    assert levers["tile_skip"].endswith(
        "; `tile_skip=true-double-continuous-s1`, `-s2` planned, not started"
    )


def test_the_lap_analysis_sentence_counts_the_replayed_episodes(tmp_path):
    """The recipe's lap analysis: 4 replayed episodes (2 finished, 1 left tiles, 1 slow), 3 of
    whose resets leave tile 0 visited; the brief form (the adopted recipe's replay follows it)
    gives the counts alone, the full form the first-pass details too."""
    import json

    def ep(kind, at_reset=(0,)):
        return {"kind": kind, "return": 900.0, "visited_at_reset": list(at_reset),
                "first_pass_tiles": 0.9, "longest_missed_run": 3}  # fmt: skip

    eps = [ep("finished"), ep("finished", ()), ep("left tiles"), ep("slow")]
    data = {"runs": [{"run": "camp/a-s0", "episodes": eps[:2], "eval_200_mean": 900.0,
                      "returns_equal_to_eval_200": 2},
                     {"run": "camp/a-s1", "episodes": eps[2:], "eval_200_mean": 900.0,
                      "returns_equal_to_eval_200": 2}]}  # fmt: skip
    (tmp_path / "carracing").mkdir()
    (tmp_path / "carracing" / FILES["lap_analysis"]).write_text(json.dumps(data))
    ctx = Context(results=tmp_path)
    brief = lap_analysis_txt(ctx, brief=True)
    assert ("replays the 4 static test episodes of `camp`: 2 finished with every tile, 1 left "
            "tiles behind, 1 never came round in time; 3 of the 4 resets leave tile 0 visited"
            ) in brief  # fmt: skip
    assert "first pass" not in brief and "equal to" not in brief
    full = lap_analysis_txt(ctx)
    assert "(every return equal to its test's)" in full
    assert "1 came round having left tiles behind (median 90 % of the tiles at the first" in full
    assert "3 of the 4 resets leave tile 0 visited" in full


def test_the_random_colour_goal_names_the_adopted_recipes_lap_replay(tmp_path):
    """The random-colour goal sentence: part1_900's complete randomized seed scores, the
    adopted RGB recipe's seed 0 stopped at 25 % and tested; its lap replay (2 random-colour
    episodes: 1 finished, 1 left tiles) is named with the stop labelled."""
    import json

    def run(campaign, name, rets, completed, gray=None):
        env = {"name": "carracing", "continuous": True, "action_set": "race8", "randomize": True}
        if gray is not None:
            env["grayscale"] = gray
        meta = {"env": env, "dqn": {"double": True}, "seed": int(name[-1]),
                "total_steps": 10 if completed else 40, "completed": completed}  # fmt: skip
        ev = {"static": {"returns": [0.0] * 100},
              "randomized": {"returns": rets, "lengths": [250] * 100}}  # fmt: skip
        car_run(tmp_path / "carracing" / campaign / name, meta, {"eval_200.json": ev})

    run("part1_900", "randomized-double-continuous-s1", [700.0] * 100, True)
    run("part1_900_rgb", "double-continuous-s0", [800.0] * 100, False, gray=False)
    ctx = Context(results=tmp_path)

    def sentence() -> str:
        cells = group_cells(discover(ctx, "carracing"))
        return goal900_sentences(ctx, cells)[0]

    assert "seed 0 (stopped at 25%) 800 [800, 800] (n = 100 tracks)" in sentence()
    assert "lap_analysis.py" not in sentence()  # no replay file yet
    eps = [{"kind": "finished", "return": 930.0}, {"kind": "left tiles", "return": 850.0}]
    lap = {"runs": [{"run": "part1_900_rgb/double-continuous-s0", "episodes": eps}]}
    (tmp_path / "carracing" / "lap_analysis_rgb.json").write_text(json.dumps(lap))
    assert sentence().endswith(
        "`experiments/lap_analysis.py` replays the 2 random-colour test episodes of the adopted "
        "recipe's seed 0 (stopped at 25%): 1 finished with every tile, 1 left tiles behind, "
        "0 never came round in time."
    )


def test_the_random_colour_paragraph_names_only_the_pairs_not_on_equal_terms(tmp_path):
    import json

    def run(name, randomize, completed=True):
        meta = {"env": {"name": "carracing", "continuous": False, "randomize": randomize},
                "dqn": {"double": False, "dueling": False}, "seed": 0, "total_steps": 10,
                "steps_done": 10 if completed else 5, "completed": completed}  # fmt: skip
        ev = {"static": {"returns": [500.0] * 4}, "randomized": {"returns": [300.0] * 4}}
        car_run(tmp_path / "carracing" / "c" / name, meta, {"eval_200.json": ev})

    run("dqn-discrete-s0", False)
    run("randomized-dqn-discrete-s0", True)
    ctx = Context(results=tmp_path)

    def paragraph() -> str:
        cells = group_cells(discover(ctx, "carracing"))
        return randomized_data(cells)["text"][0]

    assert paragraph() == (
        "@tab:random compares the random-colour training cell with its standard-colour twin, "
        "all on equal terms."
    )
    d = tmp_path / "carracing" / "c" / "randomized-dqn-discrete-s0" / "config.json"
    d.write_text(json.dumps(json.loads(d.read_text()) | {"completed": False, "steps_done": 5}))
    assert paragraph().endswith(
        "twin; not on equal terms: DQN, discrete [c / c] (stopped before the budget: "
        "`c/randomized-dqn-discrete-s0`)."
    )


def test_random_colour_conclusion_counts_the_verdicts_and_names_the_largest_gain(tmp_path):
    """The conclusion's one sentence on random-colour training: per test colour, how many
    pairs on equal terms got each verdict on the larger test set, and the pair with the largest
    difference on random-colour tracks with its means and CI (constant returns: CI = the
    difference). A pair stopped before its budget is left out of the counts."""

    def run(name, dqn, env, static, randomized, completed=True):
        meta = {"env": {"name": "carracing", **env}, "seed": 0, "dqn": dqn, "total_steps": 10,
                "steps_done": 10 if completed else 5, "completed": completed}  # fmt: skip
        ev = {"static": {"returns": [static] * 50}, "randomized": {"returns": [randomized] * 50},
              "policy": "best"}  # fmt: skip
        car_run(tmp_path / "carracing" / "camp" / name, meta, {"eval_100.json": ev})

    dd, dbl, dq = ({"double": True, "dueling": True}, {"double": True, "dueling": False},
                   {"double": False, "dueling": False})  # fmt: skip
    cont = {"continuous": True, "action_set": "race8"}
    run("rand-dd-discrete-s0", dd, {"continuous": False, "randomize": True}, 700.0, 600.0)
    run("dd-discrete-s0", dd, {"continuous": False}, 700.0, 100.0)
    run("rand-double-continuous-s0", dbl, {**cont, "randomize": True}, 500.0, 300.0)
    run("double-continuous-s0", dbl, cont, 600.0, 200.0)
    run("rand-dqn-discrete-s0", dq, {"continuous": False, "randomize": True}, 0.0, 900.0, False)
    run("dqn-discrete-s0", dq, {"continuous": False}, 0.0, 0.0)
    ctx = Context(results=tmp_path)
    cells = group_cells(discover(ctx, "carracing"))
    (summary,) = randomized_data(cells)["summary"]
    head = "Training with random colours against the same setting on standard colours (2 pairs"
    assert summary.startswith(head + " on equal terms, larger test set")
    assert "on random-colour tracks higher in 2 of 2 (largest difference: Double Dueling DQN, " \
        "discrete, camp / camp: 600 vs 100, 500 [500, 500])" in summary  # fmt: skip
    standard = summary.split("; on standard-colour tracks ")[1]
    assert sorted(standard.rstrip(".").split(", ")) == [
        "lower in 1 of 2",
        "not told apart in 1 of 2",
    ]
    # one pair on equal terms: its verdict and numbers per test colour, no counts
    del cells[next(c for c in cells if "continuous" in c and "random" in c)]
    (one,) = randomized_data(cells)["summary"]
    assert "(1 pair on equal terms, larger test set" in one
    pair = "Double Dueling DQN, discrete, camp / camp"
    rand = f"on random-colour tracks higher ({pair}: 600 vs 100, 500 [500, 500])"
    std = f"on standard-colour tracks not told apart ({pair}: 700 vs 700, 0 [0, 0])"
    assert one.endswith(f": {rand}; {std}.")


# The report as a paper: no lab-log language, every figure and table cited, within the page
# limit, and the claims its prose makes checked against the data.

LAB_LOG = [
    r"\bissue \d+",
    r"\bsession \d+",
    r"\blever",
    r"snapshot",
    r"\b[0-9a-f]{7,40}\b",
    r"load average",
    r"replay refilled",
    r"optimizer new",
    r"resumed inexactly",
]
"""Lab-log phrases the PDF's text must not hold (case-insensitive)."""


def pdf_text(pdf: Path) -> str:
    """The PDF's text, zero-width spaces (the tables' break points) removed, and the names of
    the variations' result folders (``part1_900_levers``, ``part2_levers``: paths a reader can
    look up) blanked out."""
    pypdf = pytest.importorskip("pypdf")
    text = " ".join(p.extract_text() for p in pypdf.PdfReader(pdf).pages)
    text = text.replace("\u200b\n", "").replace("\u200b", "")
    return re.sub(r"\bpart[12]\w*_levers\b", "<folder>", text)


def lab_log_hits(text: str) -> list[str]:
    """Each LAB_LOG phrase found in ``text``, in the order they occur."""
    hits = []
    for pat in LAB_LOG:
        hits += [m.group(0) for m in re.finditer(pat, text, flags=re.I)]
    return sorted(hits, key=text.find)


def test_lab_log_hits_finds_the_phrases_and_spares_upstream_references():
    assert lab_log_hits("closed in session 10, see issue 13") == ["session 10", "issue 13"]
    assert lab_log_hits("the lever, a snapshot at b96e9a3") == ["lever", "snapshot", "b96e9a3"]
    assert lab_log_hits("Gymnasium bug report #1269; 2 seeds × 100 tracks") == []


def test_every_figure_and_table_is_referenced_in_the_text():
    src = {p.name: p.read_text() for p in (ROOT / "report").glob("*.typ")}
    labels = {m for s in src.values() for m in re.findall(r"<((?:fig|tab):[\w-]+)>", s)}
    refs = {m for s in src.values() for m in re.findall(r"@((?:fig|tab):[\w-]+)", s)}
    assert labels, "no figure or table label found"
    assert not labels - refs, f"never referenced: {sorted(labels - refs)}"
    assert not refs - labels, f"references without a label: {sorted(refs - labels)}"


def test_the_delivered_pdf_reads_as_a_paper():
    """report/report.pdf as built by ``build_report.py --committed``: within 15 pages, with an
    abstract and the method verdict on its first two pages, and none of the lab log's phrases
    anywhere in its text."""
    pypdf = pytest.importorskip("pypdf")
    pdf = ROOT / "report" / "report.pdf"
    reader = pypdf.PdfReader(pdf)
    assert len(reader.pages) <= 15, len(reader.pages)
    first = " ".join(p.extract_text() for p in reader.pages[:2])
    assert "Abstract" in first and "Which method is best, and why" in first
    hits = lab_log_hits(pdf_text(pdf))
    assert not hits, hits


def test_the_methods_verdict_is_checked_against_its_intervals():
    """paper.verdict_data fails the build when the text's verdict no longer holds: a
    discrete-mode method difference that excludes 0, or more resolved differences than chance
    allows."""
    from reportgen import paper

    assert paper.tail_p(2, 16) > 0.05 and paper.tail_p(5, 16) < 0.05
    with pytest.raises(paper.ReportCheckError, match="no longer holds"):
        paper.check(False, "a claim", "its data")
    ok = {"table": {"rows": [["m", "larger", "random", "3 / 3", "1", "0", "1 [0, 2]",
                             "random higher"]]}}  # fmt: skip
    assert paper.randomized_check(ok)
    bad = {"table": {"rows": [["m", "larger", "random", "3 / 3", "1", "0", "1 [-1, 2]",
                              "not told apart"]]}}  # fmt: skip
    with pytest.raises(paper.ReportCheckError):
        paper.randomized_check(bad)


def test_the_verdict_numbers_are_the_method_tables(data):
    """The verdict quotes the comparison's own numbers: its count of resolved differences is
    the method table's, and its top setting's interval is the campaign table's."""
    v = data["p1"]["verdict"]
    rows = data["p1"]["method_table"]["rows"]
    mine = [r for r in rows if r[0].startswith(CAMPAIGNS["methods"] + ": ")]
    assert v["n_pairs"] == len(mine)
    assert v["n_sig"] == sum(r[-1] != "not told apart" for r in mine)
    camp = [r for r in data["p1"]["campaign_table"]["rows"] if r[0] == CAMPAIGNS["methods"]
            and r[1] == v["top"]["method"] and r[3] == "standard colours"
            and r[2].startswith(v["top"]["mode"])]  # fmt: skip
    assert camp and camp[0][5] == v["top"]["txt"]


def test_the_best_agents_are_in_every_mandatory_table(data):
    """The agents the report headlines (goals.toml's adopted recipes) appear in the runs table,
    the evaluation table, the 10-scenario table and the settings tables."""
    for kind in ("static", "randomized"):
        a = ADOPTED[kind]
        for key in ("runs", "eval", "per_scenario"):
            rows = data["p1"][key]["rows"]
            assert any(f"[{a['campaign']}]" in r[0] or r[0].startswith(a["campaign"] + "/")
                       for r in rows), (key, a["campaign"])  # fmt: skip
    env = {r[0]: r[1] for r in data["p1"]["env_settings"]["rows"]}
    assert "yes" in env.get("tile_skip_stop", ""), env.get("tile_skip_stop")
