"""Campaign statistics against hand-computed numbers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dqnlib.analysis import bootstrap_ci, campaign_runs, cell_table, iqm, seed_band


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
