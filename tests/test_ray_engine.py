"""The Ray Tune engine on a local Ray instance: the same run dirs as the local engine, and a
rerun skips what is done. Needs ``ray[tune]`` (the ``sweep`` extra): skipped without it, except
where the ``CI`` variable is set (``.ci/run`` sets it), where a missing ray is an error."""

from __future__ import annotations

import json
import os

import pytest

if os.environ.get("CI"):
    import ray  # CI installs the sweep extra: this test must run there, never skip
else:
    ray = pytest.importorskip("ray", reason="needs ray[tune]: pip install -e '.[sweep]'")

from dqnlib.__main__ import build_parser
from dqnlib.campaign import parse_spec, run_state
from dqnlib.ray_engine import run_ray

SPEC = """
name = "tiny_ray"
env = "CartPole-v1"
steps = 200
methods = ["dqn"]
seeds = [0]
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
[[vary]]
factor = "gamma"
dqn = { gamma = [0.9] }
"""


@pytest.fixture(scope="module")
def local_ray():
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no reports to Ray's servers
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_ray_engine_writes_the_campaign_run_dirs_and_skips_done_runs(tmp_path, local_ray):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    # A relative results root, as the CLI gives it: trials must not depend on Ray's cwd.
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        c = parse_spec(spec, results="results")
        lines = []
        assert run_ray(c, cpus_per_trial=1, log=lines.append) == 0
        assert os.getcwd() == str(tmp_path)
        assert [r.name for r in c.runs] == ["dqn-plain-s0", "gamma=0.9-dqn-plain-s0"]
        for r in c.runs:
            d = tmp_path / "results" / "CartPole-v1" / "tiny_ray" / r.name
            meta = json.loads((d / "config.json").read_text())
            assert meta["completed"] is True and meta["steps_done"] == 200
            ev = json.loads((d / "eval_4.json").read_text())
            assert len(ev["returns"]) == 4 and ev["chosen_by"] == "validation"
            assert (d / "validation.csv").exists() and (d / "model.pt").exists()
            assert run_state(c, r) == ("done", "200 steps")
        gamma = json.loads((c.root / c.runs[1].name / "config.json").read_text())["dqn"]
        assert gamma["gamma"] == 0.9
        assert any(p.is_dir() for p in (c.root / ".ray").iterdir())  # the Tuner's state
        stamp = (c.root / c.runs[0].name / "episodes.csv").stat().st_mtime_ns
        lines.clear()
        assert run_ray(c, cpus_per_trial=1, log=lines.append) == 0  # nothing left to do
        assert "ray: no run left to train or evaluate" in lines
        assert (c.root / c.runs[0].name / "episodes.csv").stat().st_mtime_ns == stamp
    finally:
        os.chdir(cwd)


def test_cli_has_the_ray_engine():
    a = build_parser().parse_args(
        ["campaign", "s.toml", "--engine", "ray", "--cpus-per-trial", "4"]
    )
    assert (a.engine, a.cpus_per_trial, a.gpus_per_trial, a.ray_address) == ("ray", 4.0, 0.0, None)
    assert build_parser().parse_args(["campaign", "s.toml"]).engine == "local"
