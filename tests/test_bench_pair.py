"""bench/recipe_throughput.py --pair: the gain of a second training beside the first."""

import doctest
import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def rt():
    sys.path.insert(0, str(ROOT))
    spec = importlib.util.spec_from_file_location(
        "recipe_throughput", ROOT / "bench" / "recipe_throughput.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def rec(variant, rnd, at_once, fps):
    return {"variant": variant, "round": rnd, "at_once": at_once, "frames_per_s": fps}


def test_pair_gain_is_the_median_over_rounds_of_the_pairs_sum_over_the_lone_run(rt):
    recs = [rec("v", 0, 1, 100.0), rec("v", 0, 2, 50.0), rec("v", 0, 2, 50.0),  # 1.0: no gain
            rec("v", 1, 1, 100.0), rec("v", 1, 2, 95.0), rec("v", 1, 2, 95.0),  # 1.9
            rec("v", 2, 1, 200.0), rec("v", 2, 2, 160.0), rec("v", 2, 2, 140.0),  # 1.5
            rec("w", 0, 1, 300.0)]  # fmt: skip
    assert rt.pair_gain(recs, "v") == 1.5
    # a round without both copies gives no ratio; a variant without any gives None
    assert rt.pair_gain([*recs[:3], rec("v", 3, 1, 100.0), rec("v", 3, 2, 10.0)], "v") == 1.0
    assert rt.pair_gain(recs, "w") is None
    assert doctest.testmod(rt).failed == 0


def test_the_readme_table_reports_medians_and_the_files_gain(monkeypatch, tmp_path):
    sys.path.insert(0, str(ROOT))
    import json

    from bench import throughput_tables as tt

    recs = [{"cpu": "Test CPU", "args": {"steps": 10, "rounds": 3}},
            rec("v", 0, 1, 100.0), rec("v", 0, 2, 90.0), rec("v", 0, 2, 80.0),
            rec("v", 1, 1, 120.0), rec("v", 1, 2, 60.0), rec("v", 1, 2, 70.0),
            rec("v", 2, 1, 110.0), rec("v", 2, 2, 50.0), rec("v", 2, 2, 100.0),
            {"summary": "median env frames/s", "pair_gain": {"v": 1.5}}]  # fmt: skip
    (tmp_path / "recipe_pair.json").write_text(json.dumps(recs))
    monkeypatch.setattr(tt, "RESULTS", tmp_path)
    lines = tt.pair_table()
    # alone: median of 100, 120, 110 = 110; each of two: median of the six = 75
    assert "| v | 110 | 75 | 1.50 |" in lines
    assert "Test CPU" in lines[0] and "3 round(s)" in lines[0]
    assert tt.pair_table("missing.json") == ["*missing.json: not measured yet.*"]
