"""experiments/colour_contrast.py: the contrast, by hand, and the split of returns it writes."""

import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
W = (0.2125, 0.7154, 0.0721)


@pytest.fixture(scope="module")
def cc():
    spec = importlib.util.spec_from_file_location(
        "colour_contrast", ROOT / "experiments" / "colour_contrast.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    yield mod
    sys.modules.pop(spec.name, None)


def test_contrast_on_hand_worked_colours(cc):
    # road gray 102 (0.2125+0.7154+0.0721 = 1); bg (102, 204, 102): gray 102 + 0.7154*102 =
    # 174.9708, 72.9708 away; grass (102, 230, 102): 0.7154*128 = 91.5712 away. RGB: 102, 128.
    gray, rgb = cc.contrast([102, 102, 102], [[102, 204, 102], [102, 230, 102]], W)
    assert gray == pytest.approx(72.9708)
    assert rgb == pytest.approx(102.0)
    # pure red against a green of the same luminance: gray 0.2125*255 = 54.1875 both, so 0 gray
    # levels apart, though the RGB distance is sqrt(255^2 + (54.1875/0.7154)^2) = 266.01
    g = 54.1875 / 0.7154
    gray, rgb = cc.contrast([255, 0, 0], [[0, g, 0]], W)
    assert gray == pytest.approx(0.0, abs=1e-9)
    assert rgb == pytest.approx((255**2 + g**2) ** 0.5)
    assert rgb == pytest.approx(266.01, abs=0.01)
    with pytest.raises(ValueError, match="at least one field colour"):
        cc.contrast([1, 2, 3], [], W)


def test_main_splits_returns_by_contrast(cc, tmp_path):
    # Two test tracks whose stock colours (domain_randomize=True) are known. Seed 1000000122:
    # road (34.72, 92.10, 77.47) gray 78.853, bg (9.53, 96.74, 47.05) gray 74.625, grass = bg
    # + 20 blue, gray 76.067 -> 2.786 levels: low contrast. Seed 1000000113: road
    # (69.29, 42.57, 125.28) gray 54.214, bg (184.25, 174.52, 98.03) gray 171.069 -> 116.855
    # levels (the committed colour_contrast_900.json has both).
    seeds = [1000000122, 1000000113]
    for name, rets, rand in (("a", [100.0, 900.0], True), ("b", [200.0, 250.0], False)):
        d = tmp_path / "camp" / name
        d.mkdir(parents=True)
        ev = {"randomized": {"seeds": seeds, "returns": rets}}
        (d / "eval_200.json").write_text(json.dumps(ev))
        meta = {"env": {"randomize": rand}, "completed": True}
        (d / "config.json").write_text(json.dumps(meta))
    out = cc.main(["--campaign", str(tmp_path / "camp"), "--out", str(tmp_path / "o.json")])
    assert json.loads((tmp_path / "o.json").read_text()) == out
    g = [t["gray_contrast"] for t in out["per_track"]]
    assert g == pytest.approx([2.786, 116.855], abs=0.002)
    assert out["low_contrast_tracks"] == 1
    a, b = out["runs"]["a"], out["runs"]["b"]
    assert (a["mean_low_contrast"], a["mean_rest"], a["below_300_low_contrast"]) == (100, 900, 1)
    assert (b["mean"], b["below_300"], b["below_300_low_contrast"]) == (225, 2, 1)
    assert a["trained_with_random_colours"] and not b["trained_with_random_colours"]


def test_main_refuses_runs_on_different_tracks(cc, tmp_path):
    for name, seeds in (("a", [1, 2]), ("b", [1, 3])):
        d = tmp_path / name
        d.mkdir()
        ev = {"randomized": {"seeds": seeds, "returns": [0.0, 0.0]}}
        (d / "eval_200.json").write_text(json.dumps(ev))
        (d / "config.json").write_text(json.dumps({"env": {}}))
    with pytest.raises(ValueError, match="test seeds differ"):
        cc.main(["--campaign", str(tmp_path), "--out", str(tmp_path / "o.json")])
    with pytest.raises(FileNotFoundError, match="no campaign folder"):
        cc.main(["--campaign", str(tmp_path / "none_here"), "--out", "x.json"])
    with pytest.raises(FileNotFoundError, match="no run under"):
        cc.main(["--campaign", str(tmp_path / "a"), "--out", "x.json"])


def test_main_refuses_empty_or_short_evaluations(cc, tmp_path, capsys):
    def write(seeds, rets):
        d = tmp_path / "a"
        d.mkdir(exist_ok=True)
        (d / "eval_200.json").write_text(
            json.dumps({"randomized": {"seeds": seeds, "returns": rets}})
        )
        (d / "config.json").write_text(json.dumps({"env": {}}))

    args = ["--campaign", str(tmp_path), "--out", str(tmp_path / "o.json")]
    write([], [])
    with pytest.raises(ValueError, match="no random-colour test tracks"):
        cc.main(args)
    write([1000000122, 1000000113], [5.0])
    with pytest.raises(ValueError, match="a: 1 random-colour returns for 2 test seeds"):
        cc.main(args)
    # a mean of -0.4 prints as 0, not "-0"
    write([1000000122, 1000000113], [-0.3, -0.5])
    cc.main(args)
    assert "a: mean 0;" in capsys.readouterr().out


def test_main_reads_several_campaigns_by_folder_and_run(cc, tmp_path):
    # Two campaign folders on the same two tracks (gray 2.786 and 116.855 levels apart, as
    # above): a run is named <folder>/<run>, and whether it saw gray or RGB frames is kept.
    seeds = [1000000122, 1000000113]
    for camp, gray in (("grey", None), ("rgb", False)):
        d = tmp_path / camp / "r-s0"
        d.mkdir(parents=True)
        ev = {
            "randomized": {
                "seeds": seeds,
                "returns": [0.0, 800.0] if gray is None else [600.0, 800.0],
            }
        }
        (d / "eval_200.json").write_text(json.dumps(ev))
        env = {"randomize": True} | ({} if gray is None else {"grayscale": gray})
        (d / "config.json").write_text(json.dumps({"env": env, "completed": gray is None}))
    out = cc.main(["--campaign", str(tmp_path / "grey"), str(tmp_path / "rgb"),
                   "--out", str(tmp_path / "o.json")])  # fmt: skip
    assert sorted(out["runs"]) == ["grey/r-s0", "rgb/r-s0"]
    g, c = out["runs"]["grey/r-s0"], out["runs"]["rgb/r-s0"]
    assert (g["frames"], c["frames"]) == ("gray", "RGB")
    assert (g["mean_low_contrast"], c["mean_low_contrast"]) == (0.0, 600.0)
    assert (g["completed"], c["completed"]) == (True, False)
    with pytest.raises(FileNotFoundError, match="no campaign folder"):
        cc.main(["--campaign", str(tmp_path / "grey"), str(tmp_path / "none"), "--out", "x.json"])
