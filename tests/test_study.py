"""Studies on the campaign runner: [[vary]] runs around a baseline, a baseline reused from
another campaign (never retrained), and the errors that name the bad key or value."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dqnlib.analysis import format_study_table, plot_factor, plot_study, study_runs, study_table
from dqnlib.campaign import parse_spec, run_campaign, run_state, summary
from dqnlib.config import preset

BASE = """
name = "base"
env = "CartPole-v1"
steps = 200
methods = ["dqn"]
seeds = [0, 1]
checkpoint_every = 100
[dqn]
hidden = [16]
buffer_size = 1000
learning_starts = 50
batch_size = 16
eps_decay_steps = 150
target_update = 50
[modes.plain]
[validation]
every = 100
tracks = 2
[test]
per_kind = [2]
"""

VARY = """
[[vary]]
factor = "gamma"
dqn = { gamma = [0.9, 0.95] }
[[vary]]
factor = "net"
labels = ["wide", "deep"]
[vary.dqn]
hidden = [[32], [16, 16]]
lr = [1e-3, 3e-4]
"""


def write(tmp_path, text, name="study.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def quiet(_m):
    pass


def test_vary_runs_are_named_by_factor_and_value_seed_by_seed(tmp_path):
    c = parse_spec(write(tmp_path, BASE.replace('"base"', '"st"') + VARY), results=tmp_path)
    names = [r.name for r in c.runs]
    assert names == [
        "dqn-plain-s0", "dqn-plain-s1",  # the baseline: the spec's main runs
        "gamma=0.9-dqn-plain-s0", "gamma=0.95-dqn-plain-s0",
        "net=wide-dqn-plain-s0", "net=deep-dqn-plain-s0",
        "gamma=0.9-dqn-plain-s1", "gamma=0.95-dqn-plain-s1",
        "net=wide-dqn-plain-s1", "net=deep-dqn-plain-s1",
    ]  # fmt: skip
    deep = c.runs[5]
    assert deep.dqn["hidden"] == [16, 16] and deep.dqn["lr"] == 3e-4 and deep.dqn["seed"] == 0
    assert deep.dqn["buffer_size"] == 1000  # everything else is the baseline's
    assert (deep.factor, deep.label, deep.group) == ("net", "deep", "net")
    gamma, net = c.factors
    assert gamma.labels == ["0.9", "0.95"] and gamma.baseline_label == "0.99"
    assert gamma.baseline_setting == {"dqn.gamma": 0.99} and gamma.numeric()
    assert net.baseline_label == "baseline" and not net.numeric()
    assert net.baseline_setting == {"dqn.hidden": [16], "dqn.lr": 1e-4}
    assert all(c.trains(r) for r in c.runs) and c.run_dir(deep) == tmp_path / "CartPole-v1" / (
        "st/net=deep-dqn-plain-s0"
    )


def test_vary_steps_and_env_settings(tmp_path):
    text = BASE + '[[vary]]\nfactor = "len"\nsteps = [100, 400]\n'
    c = parse_spec(write(tmp_path, text), results=tmp_path)
    assert [(r.name, r.steps) for r in c.runs if r.factor] == [
        ("len=100-dqn-plain-s0", 100), ("len=400-dqn-plain-s0", 400),
        ("len=100-dqn-plain-s1", 100), ("len=400-dqn-plain-s1", 400),
    ]  # fmt: skip
    car = """
name = "car"
steps = 100
methods = ["dqn"]
seeds = [0]
[env_settings]
frame_stack = 4
[[vary]]
factor = "frame_stack"
env_settings = { frame_stack = [1, 2] }
"""
    c = parse_spec(write(tmp_path, car), results=tmp_path)
    assert [r.env["frame_stack"] for r in c.runs] == [4, 1, 2]
    assert c.factors[0].baseline_label == "4"
    with pytest.raises(ValueError, match=r"unknown env_settings \['frame_stak'\].*takes"):
        parse_spec(write(tmp_path, car.replace("{ frame_stack", "{ frame_stak")))
    with pytest.raises(ValueError, match="value '4' .* is the baseline's own setting"):
        parse_spec(write(tmp_path, car.replace("[1, 2]", "[1, 4]")))
    # action_repeat's default (4) is the baseline's value when the spec does not set it
    c = parse_spec(
        write(tmp_path, car.replace("{ frame_stack = [1, 2] }", "{ action_repeat = [2] }"))
    )
    assert c.factors[0].baseline_setting == {"env.action_repeat": 4}


@pytest.mark.parametrize(
    ("vary", "message"),
    [
        ('factor = "g"\ndqn = { gamma = [0.9] }\nvalues = 1', r"unknown keys \['values'\]"),
        ('dqn = { gamma = [0.9] }', "factor=None must be a word"),
        ('factor = "a-b"\ndqn = { gamma = [0.9] }', "factor='a-b' must be a word"),
        ('factor = "g"', "nothing varies"),
        ('factor = "g"\ndqn = { gamma = 0.9 }', "dqn.gamma=0.9 must be a non-empty list"),
        ('factor = "g"\ndqn = { gamma = [0.9], lr = [1e-3, 1e-4] }\nlabels = ["a"]',
         "lists differ in length"),
        ('factor = "g"\ndqn = { gamma = [0.9], lr = [1e-3] }', "give labels"),
        ('factor = "g"\ndqn = { hidden = [[8]] }', "a value is not a number/word"),
        ('factor = "g"\ndqn = { gamma = [0.9, 0.8] }\nlabels = ["a", "a"]', "repeat a name"),
        ('factor = "g"\ndqn = { gamma = [0.9] }\nlabels = ["a b"]', "must be 1 words"),
        ('factor = "g"\ndqn = { gamma = [1.5] }', "run g=1.5-dqn-plain-s0: gamma=1.5 is out"),
        ('factor = "g"\ndqn = { gama = [0.9] }', r"unknown DQNConfig field\(s\) \['gama'\]"),
        ('factor = "g"\ndqn = { seed = [7] }', "dqn.seed cannot vary"),
        ('factor = "g"\ndqn = { gamma = [0.99] }', "'0.99' .* is the baseline's own setting"),
        ('factor = "g"\nsteps = [0]', r"steps=\[0\] must be integers >= 1"),
        ('factor = "g"\ndqn = { gamma = [0.9] }\n[[vary]]\nfactor = "g"\ndqn = { lr = [1.0] }',
         "factor 'g' is listed twice"),
    ],
)  # fmt: skip
def test_vary_errors_name_the_key_and_what_is_allowed(tmp_path, vary, message):
    with pytest.raises(ValueError, match=message):
        parse_spec(write(tmp_path, BASE + "[[vary]]\n" + vary + "\n"))


def test_a_baseline_in_another_campaign_is_reused_never_retrained(tmp_path):
    results = tmp_path / "results"
    study_text = BASE.replace('name = "base"', 'name = "st"\nbaseline = "base"') + (
        '[[vary]]\nfactor = "gamma"\ndqn = { gamma = [0.9] }\n'
    )
    study = parse_spec(write(tmp_path, study_text), results=results)
    base_runs = [r for r in study.runs if not study.trains(r)]
    assert [r.name for r in base_runs] == ["dqn-plain-s0", "dqn-plain-s1"]
    assert study.run_dir(base_runs[0]) == results / "CartPole-v1" / "base" / "dqn-plain-s0"
    # Not trained yet: the study leaves them to their campaign and trains only its own runs.
    assert run_state(study, base_runs[0]) == ("elsewhere", "campaign base trains it (new)")
    assert run_campaign(study, log=quiet) == 0
    assert not (results / "CartPole-v1" / "base").exists()
    assert [run_state(study, r)[0] for r in study.runs] == ["elsewhere"] * 2 + ["done"] * 2
    # The baseline campaign trains them; the study then counts them done, and rerunning it
    # touches nothing of theirs.
    base = parse_spec(write(tmp_path, BASE, "base.toml"), results=results)
    assert run_campaign(base, log=quiet) == 0
    stamp = (study.run_dir(base_runs[0]) / "episodes.csv").stat().st_mtime_ns
    study = parse_spec(write(tmp_path, study_text), results=results)  # checks base's spec
    assert run_state(study, base_runs[0]) == ("done", "200 steps (in base)")
    assert run_campaign(study, log=quiet) == 0
    assert (study.run_dir(base_runs[0]) / "episodes.csv").stat().st_mtime_ns == stamp
    assert "done: 4" in summary(study)
    # A baseline that differs from the other campaign's runs is an error at parse time...
    with pytest.raises(ValueError, match=r"differs from campaign 'base''s in \{'dqn.lr'"):
        parse_spec(write(tmp_path, study_text.replace("[dqn]\n", "[dqn]\nlr = 0.01\n")),
                   results=results)  # fmt: skip
    with pytest.raises(ValueError, match="validation=.* but baseline campaign 'base' has"):
        parse_spec(write(tmp_path, study_text.replace("tracks = 2", "tracks = 3")),
                   results=results)  # fmt: skip
    with pytest.raises(ValueError, match="baseline run dqn-plain-s2 is not in campaign 'base'"):
        parse_spec(write(tmp_path, study_text.replace("seeds = [0, 1]", "seeds = [2]")),
                   results=results)  # fmt: skip
    # ...and, without that campaign's frozen spec, its run dirs' config.json is checked.
    (results / "CartPole-v1" / "base" / "spec.toml").unlink()
    other = parse_spec(write(tmp_path, study_text.replace("steps = 200", "steps = 300")),
                       results=results)  # fmt: skip
    state, detail = run_state(other, other.runs[0])
    assert state == "mismatch" and "'steps': (300, 200)" in detail
    assert run_campaign(other, only=["dqn-plain-s0"], log=quiet) == 0  # left alone
    assert (study.run_dir(base_runs[0]) / "episodes.csv").stat().st_mtime_ns == stamp


def test_status_estimates_the_time_left_from_the_studys_own_runs(tmp_path):
    """The baseline's runs trained fast (200 frames in 36 s each), the study's done run slowly
    (200 frames in 3600 s): its 200 frames left take 1.0 h at the study's own rate (0.3 h at
    the rate of all three runs, 600 frames in 3672 s)."""
    import csv

    results = tmp_path / "results"
    base = parse_spec(write(tmp_path, BASE, "base.toml"), results=results)
    assert run_campaign(base, log=quiet) == 0
    for r in base.runs:  # the baseline's wall time: 36 s per run
        path = base.run_dir(r) / "episodes.csv"
        with open(path) as f:
            rows = list(csv.DictReader(f))
        rows[-1]["wall_time"] = "36"
        with open(path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    text = BASE.replace('name = "base"', 'name = "st"\nbaseline = "base"')
    text += '[[vary]]\nfactor = "gamma"\ndqn = { gamma = [0.9] }\n'
    study = parse_spec(write(tmp_path, text), results=results)
    own_done = next(r for r in study.runs if study.trains(r))
    d = study.run_dir(own_done)
    d.mkdir(parents=True)
    (d / "config.json").write_text(
        json.dumps({"completed": True, "steps_done": 200, "frames_done": 200})
    )
    (d / "eval_4.json").write_text("{}")
    (d / "episodes.csv").write_text("episode,frames,wall_time\n0,200,3600\n")
    assert [run_state(study, r)[0] for r in study.runs] == ["done", "done", "done", "new"]
    assert summary(study).splitlines()[-1] == (
        "  left to train: 200 env frames, ~1.0 h at the rate of its own done runs on one "
        "worker (test evaluations not included)"
    )


def test_baseline_errors(tmp_path):
    with pytest.raises(ValueError, match="baseline='a b' must be a campaign name"):
        parse_spec(write(tmp_path, BASE.replace('name = "base"', 'name = "x"\nbaseline = "a b"')))
    with pytest.raises(ValueError, match="baseline='base' is this campaign"):
        parse_spec(
            write(tmp_path, BASE.replace('name = "base"', 'name = "base"\nbaseline = "base"'))
        )


# ---------------------------------------------------------------------------- per-factor results
def _fake_run(d, returns, val=None, episodes=None, completed=True, steps=200):
    """A run dir as train + evaluate leave it: config.json, eval_4.json, the two CSV logs."""
    d.mkdir(parents=True)
    meta = {"completed": completed, "steps_done": steps if completed else steps // 2}
    (d / "config.json").write_text(json.dumps(meta))
    if completed:
        (d / "eval_4.json").write_text(json.dumps({"returns": returns}))
    for name, col, pts in (("validation.csv", "mean", val), ("episodes.csv", "return", episodes)):
        if pts:
            lines = [f"steps,{col}"] + [f"{s},{y}" for s, y in pts]
            (d / name).write_text("\n".join(lines) + "\n")


def test_study_table_and_figures_from_run_dirs(tmp_path):
    results = tmp_path / "results"
    text = BASE.replace('name = "base"', 'name = "st"\nbaseline = "base"') + VARY
    study = parse_spec(write(tmp_path, text), results=results)
    base, st = results / "CartPole-v1" / "base", study.root
    _fake_run(base / "dqn-plain-s0", [10, 20, 30, 40], val=[(100, 0), (200, 20)],
              episodes=[(50, 0), (150, 10), (200, 10)])  # fmt: skip
    _fake_run(base / "dqn-plain-s1", [50, 50, 50, 50], val=[(100, 10), (200, 10)])
    _fake_run(st / "gamma=0.9-dqn-plain-s0", [0, 0, 0, 0], val=[(100, 4), (200, 8), (300, 99)])
    _fake_run(st / "gamma=0.9-dqn-plain-s1", [], completed=False)
    _fake_run(st / "gamma=0.95-dqn-plain-s0", [100] * 4)
    _fake_run(st / "gamma=0.95-dqn-plain-s1", [200] * 4)
    runs = {r["name"]: r for r in study_runs(study)}
    assert runs["dqn-plain-s0"]["factor"] == "baseline" and runs["dqn-plain-s0"]["completed"]
    assert runs["dqn-plain-s0"]["val_auc"] == pytest.approx(10.0)  # (0 + 20) / 2
    assert runs["dqn-plain-s0"]["train_auc"] == pytest.approx((100 * 5 + 50 * 10) / 150)
    # the point at step 300 lies past the 200-step budget: left out
    assert runs["gamma=0.9-dqn-plain-s0"]["val_auc"] == pytest.approx(6.0)
    rows = study_table(study)
    keys = ("factor", "value", "is_baseline", "seeds", "unfinished")
    assert [tuple(r[k] for k in keys) for r in rows] == [
        ("gamma", "0.99", True, 2, 0), ("gamma", "0.9", False, 1, 1),
        ("gamma", "0.95", False, 2, 0), ("net", "baseline", True, 2, 0),
        ("net", "wide", False, 0, 2), ("net", "deep", False, 0, 2),
    ]  # fmt: skip
    b, g09, g095 = rows[:3]
    assert b["mean"] == pytest.approx(300 / 8) and b["seed_means"] == [25.0, 50.0]
    assert b["val_auc"] == pytest.approx(10.0) and b["val_auc_seeds"] == [10.0, 10.0]
    lo, hi = b["mean_ci"]
    assert 10 <= lo <= 300 / 8 <= hi <= 50
    assert g09["mean"] == 0 and g09["mean_ci"] == (0.0, 0.0) and g09["val_auc"] == 6.0
    assert g095["mean"] == 150 and g095["seed_means"] == [100.0, 200.0]
    assert np.isnan(g095["val_auc"]) and np.isnan(rows[4]["mean"])  # no curves / no runs
    md = format_study_table(rows)
    assert "| gamma | **0.99** (baseline) | 2 | 37.5 [" in md and "| 1 (+1 unfinished) |" in md
    paths = plot_study(study, tmp_path / "fig")
    assert [p.name for p in paths] == ["study_gamma.png", "study_net.png"]
    assert all(p.stat().st_size > 1000 for p in paths)
    fig = plot_factor(study, "gamma", rows)  # numeric: by value, the baseline marked
    ticks = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    assert ticks == ["0.9", "0.95", "0.99\n(baseline)"]
    with pytest.raises(
        ValueError, match=r"unknown factor 'gama'; the study has \['gamma', 'net'\]"
    ):
        plot_factor(study, "gama", rows)


def test_a_reused_baseline_brings_its_campaigns_further_seeds_of_the_same_settings(tmp_path):
    # The baseline campaign trained seeds 0-3 of the cell; the study lists seeds 0 and 1. Seed 2
    # has the same settings but the seed (a field added later, dropout, missing: its default):
    # it counts as a baseline seed. Seed 3's lr differs and seed 4 is unfinished: left out.
    results = tmp_path / "results"
    study_text = BASE.replace('name = "base"', 'name = "st"\nbaseline = "base"') + (
        '[[vary]]\nfactor = "gamma"\ndqn = { gamma = [0.9] }\n'
    )
    study = parse_spec(write(tmp_path, study_text), results=results)
    base = results / "CartPole-v1" / "base"
    main = study.runs[0]  # the spec's settings of the cell, as train saves them
    dqn = preset(main.method, **main.dqn).to_dict()
    for seed, returns, change, done in ((0, [10] * 4, {}, True), (1, [20] * 4, {}, True),
                                        (2, [60] * 2, {"dropout": None}, True),
                                        (3, [90] * 4, {"lr": 1e-3}, True),
                                        (4, [90] * 4, {}, False)):  # fmt: skip
        _fake_run(base / f"dqn-plain-s{seed}", returns, completed=done)
        mine = {k: v for k, v in {**dqn, **change, "seed": seed}.items() if v is not None}
        meta = {"dqn": mine, "env": main.env, "total_steps": main.steps,
                "completed": done, "steps_done": main.steps if done else 100}  # fmt: skip
        (base / f"dqn-plain-s{seed}" / "config.json").write_text(json.dumps(meta))
    runs = study_runs(study)
    baseline = [(r["name"], r["completed"], r.get("extra_seed", False))
                for r in runs if r["factor"] == "baseline"]  # fmt: skip
    assert baseline == [("dqn-plain-s0", True, False), ("dqn-plain-s1", True, False),
                        ("dqn-plain-s2", True, True)]  # fmt: skip
    row = study_table(study, runs)[0]
    assert row["is_baseline"] and row["seeds"] == 3 and row["unfinished"] == 0
    assert row["seed_means"] == [10.0, 20.0, 60.0]
    # the mean of the seed means: seed 2 has 2 tracks, not 4 (the pooled mean would be 24)
    assert row["n"] == 10 and row["mean"] == pytest.approx(30.0)


def test_a_factor_may_run_on_some_of_the_seeds_only(tmp_path):
    text = BASE.replace('"base"', '"st"') + VARY.replace(
        "dqn = { gamma = [0.9, 0.95] }", "dqn = { gamma = [0.9, 0.95] }\nseeds = [1]"
    )
    c = parse_spec(write(tmp_path, text), results=tmp_path)
    assert [r.name for r in c.runs] == [
        "dqn-plain-s0", "dqn-plain-s1",
        "net=wide-dqn-plain-s0", "net=deep-dqn-plain-s0",
        "gamma=0.9-dqn-plain-s1", "gamma=0.95-dqn-plain-s1",
        "net=wide-dqn-plain-s1", "net=deep-dqn-plain-s1",
    ]  # fmt: skip
    # a seed beyond the main runs' (more seeds of a value that paid): the main runs' settings
    # with that seed, after every main seed's runs; no baseline run of it is planned
    more = parse_spec(write(tmp_path, text.replace("seeds = [1]", "seeds = [1, 5]")),
                      results=tmp_path)  # fmt: skip
    assert [r.name for r in more.runs][-2:] == ["gamma=0.9-dqn-plain-s5", "gamma=0.95-dqn-plain-s5"]
    s5, s1 = more.runs[-1], next(r for r in more.runs if r.name == "gamma=0.95-dqn-plain-s1")
    assert s5.seed == 5 and s5.dqn == {**s1.dqn, "seed": 5} and s5.env == s1.env
    assert (s5.factor, s5.label, s5.steps) == (s1.factor, s1.label, s1.steps)
    assert "dqn-plain-s5" not in {r.name for r in more.runs}
    for bad in ("[-1]", "[1, 1]", "[true]", "[]"):
        with pytest.raises(ValueError, match=r"must be a non-empty list of distinct integers"):
            parse_spec(write(tmp_path, text.replace("seeds = [1]", f"seeds = {bad}")),
                       results=tmp_path)  # fmt: skip
