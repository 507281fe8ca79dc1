"""Campaign statistics against hand-computed numbers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dqnlib.analysis import (
    bootstrap_ci,
    campaign_runs,
    cell_table,
    estimate,
    iqm,
    seed_band,
)


def test_iqm_is_the_middle_half_mean():
    assert iqm([0, 1, 2, 3, 4, 5, 6, 7]) == pytest.approx((2 + 3 + 4 + 5) / 4)
    assert iqm([10, -1000, 11, 12]) == pytest.approx((10 + 11) / 2)  # sorted: -1000 10 11 12
    assert np.isnan(iqm([]))


def test_bootstrap_ci_brackets_the_mean_and_collapses_on_constants():
    lo, hi = bootstrap_ci([[5.0, 5.0], [5.0]])
    assert lo == hi == 5.0
    rng = np.random.default_rng(1)
    groups = [rng.normal(100, 10, 50) for _ in range(3)]
    lo, hi = bootstrap_ci(groups)
    m = np.mean(np.concatenate(groups))
    assert lo < m < hi and hi - lo < 20


def test_one_bootstrap_gives_the_notebook_and_the_report_the_same_interval():
    rng = np.random.default_rng(7)
    one = list(rng.normal(800, 120, 100))
    assert bootstrap_ci([one]) == estimate([one])[1:]  # a run's row in notebook 01 = README
    seeds = [list(rng.normal(900, 50, 100)) for _ in range(3)]
    assert bootstrap_ci(seeds) == estimate(seeds)[1:] == bootstrap_ci(seeds[::-1])
    assert bootstrap_ci(seeds, stat=iqm) == bootstrap_ci(seeds[::-1], stat=iqm)
    # an explicit seed keeps the old pooled draws (the action-set pilot's committed intervals)
    assert bootstrap_ci([one], seed=0) != bootstrap_ci([one])


def test_seed_band_interpolates_within_each_curve():
    grid = np.array([0.0, 5.0, 10.0, 20.0])
    mean, lo, hi = seed_band([(np.array([0, 10]), np.array([0, 10])),
                              (np.array([0, 20]), np.array([10, 30]))], grid)  # fmt: skip
    assert mean[1] == pytest.approx((5 + 15) / 2) and lo[1] == 5 and hi[1] == 15
    assert mean[3] == 30  # only the longer curve reaches x = 20


def _run(root, name, double, continuous, seed, completed, static, rand):
    d = root / name
    d.mkdir(parents=True)
    cfg = {"dqn": {"double": double, "dueling": False, "seed": seed},
           "env": {"name": "carracing", "continuous": continuous}, "seed": seed,
           "completed": completed, "steps_done": 10, "total_steps": 10}  # fmt: skip
    (d / "config.json").write_text(json.dumps(cfg))
    ev = {"static": {"returns": static}, "randomized": {"returns": rand},
          "returns": static + rand}  # fmt: skip
    (d / "eval_100.json").write_text(json.dumps(ev))


def test_cell_table_counts_completed_seeds_only(tmp_path):
    _run(tmp_path, "dqn-discrete-s0", False, False, 0, True, [100.0, 300.0], [0.0, 200.0])
    _run(tmp_path, "dqn-discrete-s1", False, False, 1, True, [500.0, 500.0], [100.0, 100.0])
    _run(tmp_path, "dqn-discrete-s2", False, False, 2, False, [900.0, 900.0], [900.0, 900.0])
    _run(tmp_path, "double-continuous-s0", True, True, 0, True, [1.0], [3.0])
    rows = cell_table(campaign_runs(tmp_path))
    assert [(r["method"], r["mode"], r["seeds"], r["unfinished"]) for r in rows] == [
        ("double", "continuous", 1, 0), ("dqn", "discrete", 2, 1)]  # fmt: skip
    dqn = rows[1]
    assert dqn["all"]["n"] == 8 and dqn["all"]["mean"] == pytest.approx(1800 / 8)
    assert dqn["static"]["mean"] == pytest.approx(350.0)
    assert dqn["randomized"]["mean"] == pytest.approx(100.0)
    lo, hi = dqn["all"]["mean_ci"]
    assert lo <= 1800 / 8 <= hi


def test_cell_table_mean_is_the_centre_its_interval_is_drawn_around(tmp_path):
    """Seeds with unequal track counts: the row's mean is the mean of the seed means (the
    statistic the bootstrap resamples), not the pooled mean."""
    _run(tmp_path, "dqn-discrete-s0", False, False, 0, True, [100.0] * 4, [100.0] * 4)
    _run(tmp_path, "dqn-discrete-s1", False, False, 1, True, [400.0], [400.0])
    row = cell_table(campaign_runs(tmp_path))[0]
    assert row["static"]["mean"] == pytest.approx(250.0)  # pooled would be 160
    assert row["all"]["mean"] == pytest.approx(250.0)
    lo, hi = row["static"]["mean_ci"]
    assert lo <= 250.0 <= hi


def test_campaign_runs_names_the_inexact_resumes(tmp_path):
    """config.json's resumes: an exact one (replay restored) is not listed; one whose replay
    was refilled (a fresh clone without the checkpoint) and a restart are, by step."""
    _run(tmp_path, "dqn-discrete-s0", False, False, 0, True, [1.0], [2.0])
    _run(tmp_path, "dqn-discrete-s1", False, False, 1, True, [1.0], [2.0])
    cfg_path = tmp_path / "dqn-discrete-s1" / "config.json"
    cfg = json.loads(cfg_path.read_text())
    cfg["resumes"] = [{"step": 5, "replay": "restored"}, {"step": 7, "replay": "refilled"},
                      {"step": 0, "replay": "restart"}]  # fmt: skip
    cfg_path.write_text(json.dumps(cfg))
    runs = {r["name"]: r for r in campaign_runs(tmp_path)}
    assert runs["dqn-discrete-s0"]["inexact_resumes"] == []
    assert runs["dqn-discrete-s1"]["inexact_resumes"] == [7, 0]


@pytest.mark.parametrize(
    ("conv", "boxes", "total"),
    [
        # Nature trunk: (84 - 8) / 4 + 1 = 20, (20 - 4) / 2 + 1 = 9, 9 - 3 + 1 = 7; params
        # 4*32*64 + 32, 32*64*16 + 64, 64*64*9 + 64; head 3136*256 + 256 and 256*5 + 5.
        (
            [[32, 8, 4], [64, 4, 2], [64, 3, 1]],
            [
                "conv 32, 8x8/4\n-> 32x20x20\n8,224 p",
                "conv 64, 4x4/2\n-> 64x9x9\n32,832 p",
                "conv 64, 3x3/1\n-> 64x7x7\n36,928 p",
            ],  # fmt: skip
            8_224 + 32_832 + 36_928 + 803_072 + 1_285,
        ),
        # the campaign's trunk: 4*16*64 + 16, 16*32*16 + 32; head 2592*256 + 256, 256*5 + 5
        (
            [[16, 8, 4], [32, 4, 2]],
            ["conv 16, 8x8/4\n-> 16x20x20\n4,112 p", "conv 32, 4x4/2\n-> 32x9x9\n8,224 p"],
            4_112 + 8_224 + 663_808 + 1_285,
        ),
    ],
)
def test_network_diagram_draws_every_conv_layer(conv, boxes, total):
    """One box per conv layer, strided ones included (dqnlib.kernels.StridedConv2d), with
    kernel/stride, output shape and parameters; the title's total counts every layer."""
    import matplotlib

    matplotlib.use("Agg")
    from dqnlib.networks import build_qnet
    from dqnlib.plots import network_diagram

    net = build_qnet((4, 84, 84), 5, conv, (256,), False)
    ax = network_diagram(net, (4, 84, 84))
    texts = [t.get_text() for t in ax.texts]
    assert [t for t in texts if t.startswith("conv")] == boxes
    assert ax.get_title() == f"({total:,} parameters)"


def _curve_run(root, name, seed, *, completed=True, randomize=False, val=(), train=()):
    d = root / name
    d.mkdir(parents=True)
    cfg = {"dqn": {"double": True, "dueling": False, "seed": seed}, "seed": seed,
           "env": {"name": "carracing", "continuous": False, "randomize": randomize},
           "completed": completed}  # fmt: skip
    (d / "config.json").write_text(json.dumps(cfg))
    (d / "validation.csv").write_text(
        "frames,mean\n" + "".join(f"{f},{m}\n" for f, m in val))  # fmt: skip
    (d / "episodes.csv").write_text(
        "frames,return\n" + "".join(f"{f},{r}\n" for f, r in train))  # fmt: skip


def test_campaign_curves_plot_the_seed_mean_and_band_of_completed_runs(tmp_path):
    """Validation return: seed 0 rises 0 -> 600 over 0..600 frames, seed 1 is 200 flat, so at
    x the mean is (x + 200) / 2 and the band is [min, max]; an unfinished seed (900 flat) and
    a random-colour run (-50 flat) are left out. Training return: rolling 20 of a constant is
    that constant, so the train line is the mean of 100 and 300."""
    import matplotlib

    matplotlib.use("Agg")
    from dqnlib.analysis import plot_campaign_curves

    flat = [(0, 200), (600, 200)]
    _curve_run(tmp_path, "double-discrete-s0", 0, val=[(0, 0), (600, 600)],
               train=[(f, 100) for f in range(0, 601, 100)])  # fmt: skip
    _curve_run(tmp_path, "double-discrete-s1", 1, val=flat,
               train=[(f, 300) for f in range(0, 601, 100)])  # fmt: skip
    _curve_run(tmp_path, "double-discrete-s2", 2, completed=False, val=[(0, 900), (900, 900)])
    _curve_run(tmp_path, "randomized-double-discrete-s0", 0, randomize=True,
               val=[(0, -50), (600, -50)])  # fmt: skip
    fig = plot_campaign_curves(tmp_path, completed_only=True)
    (ax,) = fig.axes
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert set(lines) == {"double train (2/2 done)", "double validation", "200 (the brief's bar)"}
    x, y = lines["double validation"].get_data()
    assert x.max() == 600  # the unfinished seed's 900 frames are not on the grid
    assert np.allclose(y, (x + 200) / 2)
    assert np.allclose(lines["double train (2/2 done)"].get_data()[1], 200)
    assert len(ax.collections) == 2  # the min-max bands: training, then validation
    verts = ax.collections[1].get_paths()[0].vertices
    at_450 = verts[np.isclose(verts[:, 0], 450, atol=600 / 199 / 2)][:, 1]
    assert at_450.min() == pytest.approx(200, abs=4) and at_450.max() == pytest.approx(450, abs=4)
    assert ax.get_title() == "discrete mode"
