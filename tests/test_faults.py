"""Hostile-user cases (issue 10): run directories, the command line and config files.

Each test names its case number in the issue. Runs are tiny CartPole budgets; files that would
run code (pickles, ``module:EnvId`` env names) write a marker file if they ever do.
"""

from __future__ import annotations

import csv
import errno
import inspect
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.wrappers import FrameStackObservation

from dqnlib import __main__ as cli
from dqnlib import config as config_module
from dqnlib import runs
from dqnlib.carracing import make_carracing
from dqnlib.config import DQNConfig, preset
from dqnlib.envs import make_env
from dqnlib.networks import build_qnet
from dqnlib.runs import (
    CheckpointError,
    RunLockedError,
    load_policy,
    read_episodes,
    safe_load,
    save_json,
    save_model,
)
from dqnlib.train import train

SMALL = dict(
    hidden=(16,),
    buffer_size=2_000,
    learning_starts=64,
    batch_size=32,
    target_update=100,
    eps_decay_steps=500,
    lr=1e-3,
    seed=3,
)
CLI_SETS = [f"{k}={json.dumps(v)}" for k, v in SMALL.items()]  # the same config from the CLI


def small(**overrides) -> DQNConfig:
    return preset("dqn", **{**SMALL, **overrides})


def fake_run(run_dir: Path, obs_shape=(4,), n_actions=2, cfg=None, env=None) -> Path:
    """A run dir as training leaves it (config.json + model.pt), without training."""
    cfg = cfg or small()
    net = build_qnet(obs_shape, n_actions, cfg.conv, cfg.hidden, cfg.dueling)
    w = runs.half_state(net)
    save_model(run_dir / "model.pt", obs_shape, n_actions, cfg, {"best": w, "final": w})
    save_json(
        run_dir / "config.json",
        {"dqn": cfg.to_dict(), "env": env or {"name": "CartPole-v1"}, "total_steps": 100},
    )
    return run_dir


def cli_err(capsys, *args) -> tuple[int, str]:
    """Run the CLI in-process: (return code, stderr)."""
    rc = cli.main([str(a) for a in args])
    return rc, capsys.readouterr().err


def one_line_error(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]


# --- 6. env names from a file never import code -------------------------------------------------


def test_6_module_env_name_in_config_json_does_not_import(tmp_path, monkeypatch, capsys):
    marker = tmp_path / "imported"
    mod = "faults_case6_payload"
    (tmp_path / f"{mod}.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    monkeypatch.syspath_prepend(str(tmp_path))  # as `python -m` puts the working directory first
    monkeypatch.chdir(tmp_path)
    run_dir = fake_run(tmp_path / "run", env={"name": f"{mod}:CartPole-v1"})

    rc, err = cli_err(capsys, "eval", "--run-dir", run_dir, "--no-progress")
    assert rc == 2 and "module:EnvId" in one_line_error(err)
    assert not marker.exists()
    rc, err = cli_err(capsys, "train", "--run-dir", run_dir, "--resume", "--steps", 10)
    assert rc == 2 and "module:EnvId" in one_line_error(err)
    assert not marker.exists()
    with pytest.raises(ValueError, match="not allowed"):
        make_env({"name": f"{mod}:CartPole-v1"})
    with pytest.raises(ValueError, match="unknown env"):
        make_env({"name": "NoSuchEnv-v0"})
    assert not marker.exists() and mod not in sys.modules
    assert make_env({"name": "CartPole-v1"}).spec.id == "CartPole-v1"  # plain ids still work


# --- 7. model.pt checked against the env and for size, before any net is built ------------------


def test_7_model_for_another_env_is_refused_clearly(tmp_path, capsys):
    run_dir = fake_run(tmp_path, obs_shape=(8,), n_actions=4)  # a LunarLander-sized model
    rc, err = cli_err(capsys, "eval", "--run-dir", run_dir, "--no-progress")
    line = one_line_error(err)
    assert rc == 2 and "model.pt" in line and "(8,)" in line and "(4,)" in line
    assert "mat1" not in line
    fake_run(tmp_path, obs_shape=(4,), n_actions=3)
    rc, err = cli_err(capsys, "eval", "--run-dir", run_dir, "--no-progress")
    assert rc == 2 and "3 actions" in one_line_error(err)
    with pytest.raises(CheckpointError, match="shape"):
        load_policy(run_dir, obs_shape=(5,), n_actions=3)


def test_7_small_model_file_describing_a_huge_net_allocates_nothing(tmp_path, monkeypatch):
    path = tmp_path / "model.pt"
    tiny = runs.half_state(build_qnet((4,), 2, (), (4,), False))
    save_model(path, (4,), 2, small(hidden=(1_000_000_000,)), {"best": tiny, "final": tiny})
    assert path.stat().st_size < 10_000
    real_build = config_module.build_qnet

    def build_only_on_meta(*args, **kwargs):  # a real build would allocate ~16 GB
        assert torch.get_default_device().type == "meta", "built a real net for a huge config"
        return real_build(*args, **kwargs)

    monkeypatch.setattr(config_module, "build_qnet", build_only_on_meta)
    with pytest.raises(CheckpointError) as e:
        load_policy(path)
    assert str(path) in str(e.value) and "parameters" in str(e.value)
    # Weights that do not match the net the config describes are refused before building too.
    save_model(path, (4,), 2, small(hidden=(32,)), {"best": tiny, "final": tiny})
    with pytest.raises(CheckpointError, match="do not fit"):
        load_policy(path)


# --- 8. types: booleans are booleans, integers integers -----------------------------------------


@pytest.mark.parametrize(
    "field, value",
    [
        ("double", "False"),
        ("dueling", 1),
        ("seed", -1),
        ("seed", 1.5),
        ("seed", 2**40),
        ("buffer_size", 1500.5),
        ("batch_size", True),
        ("gamma", True),
        ("tau", "0.5x"),
        ("lr", "1e-3"),
        ("grad_clip", "10"),
        ("hidden", [1.5]),
        ("hidden", "[256,"),
        ("conv", [[32, 8, 4.5]]),
        ("loss", ["mse"]),
    ],
)
def test_8_dqnconfig_rejects_wrong_types(field, value):
    with pytest.raises(ValueError) as e:
        DQNConfig(**{field: value})
    assert f"{field}=" in str(e.value)


def test_8_dqnconfig_normalises_json_numbers():
    cfg = DQNConfig(gamma=1, lr=1, hidden=[8], conv=[[4, 3, 1]])
    assert isinstance(cfg.gamma, float) and cfg.hidden == (8,) and cfg.conv == ((4, 3, 1),)
    assert DQNConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


@pytest.mark.parametrize(
    "kwargs",
    [
        {"continuous": "False"},
        {"randomize": 1},
        {"grayscale": "yes"},
        {"crop_bar": None},
        {"fast": 0},
        {"frame_stack": 2.0},
        {"action_repeat": True},
        {"early_stop_patience": True},
        {"early_stop_patience": 2.5},
        {"early_stop_grace": -1},
        {"same_track": True},
        {"same_track": -1},
        {"same_track": "7"},
        {"resize": True},
        {"max_episode_steps": 10.5},
        {"lap_complete_percent": "0.9"},
        {"action_set": ["basic5"]},
    ],
)
def test_8_make_carracing_rejects_wrong_types(kwargs):
    (name,) = kwargs
    with pytest.raises(ValueError, match=f"{name}="):
        make_carracing(**kwargs)


def test_8_cli_values_keep_their_types(tmp_path, capsys):
    assert cli.parse_sets(["double=False", "dueling=True", "grad_clip=None"], "--set") == {
        "double": False,
        "dueling": True,
        "grad_clip": None,
    }
    assert cli.parse_sets(["continuous=False", "action_set=basic5"], "--env-set") == {
        "continuous": False,
        "action_set": "basic5",
    }
    for bad in ("seed=1.5", "seed=-1", "buffer_size=1500.5", "gamma=true", 'double="False"'):
        rc, err = cli_err(
            capsys, "train", "--env", "CartPole-v1", "--steps", 10, "--set", bad,
            "--run-dir", tmp_path / "r", "--no-progress",
        )  # fmt: skip
        assert rc == 2 and bad.split("=")[0] + "=" in one_line_error(err)
    assert not (tmp_path / "r").exists()


# --- 9. one-line errors, not tracebacks ---------------------------------------------------------


def test_9_config_json_without_env_block(tmp_path, capsys):
    run_dir = fake_run(tmp_path)
    save_json(run_dir / "config.json", {"dqn": small().to_dict()})
    for args in (("eval",), ("train", "--resume", "--steps", 10)):
        rc, err = cli_err(capsys, *args, "--run-dir", run_dir, "--no-progress")
        line = one_line_error(err)
        assert rc == 2 and "config.json" in line and "'env'" in line


def test_9_threads_must_be_positive(tmp_path, capsys):
    for cmd in (["train", "--steps", "10"], ["eval"]):
        with pytest.raises(SystemExit) as e:
            cli.main([*cmd, "--run-dir", str(tmp_path), "--threads", "0"])
        assert e.value.code == 2
        assert "--threads: 0 is not allowed" in capsys.readouterr().err


def test_9_full_disk_at_a_checkpoint_names_the_file(tmp_path, monkeypatch, capsys):
    real_replace = os.replace
    writes = []

    def disk_full_at_second_checkpoint(src, dst):
        if Path(dst).name == "checkpoint.pt":
            writes.append(dst)
            if len(writes) == 2:
                raise OSError(errno.ENOSPC, "No space left on device")
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", disk_full_at_second_checkpoint)
    run_dir = tmp_path / "run"
    args = ["train", "--env", "CartPole-v1", "--method", "dqn", "--steps", 600]
    args += [x for s in CLI_SETS for x in ("--set", s)]
    rc, err = cli_err(
        capsys, *args, "--run-dir", run_dir, "--checkpoint-every", 100, "--no-progress"
    )
    line = one_line_error(err)
    assert rc == 2 and str(run_dir / "checkpoint.pt") in line
    assert "No space left" in line and "intact" in line
    assert safe_load(run_dir / "checkpoint.pt")["step"] >= 100  # the first one, whole
    assert not [p for p in run_dir.iterdir() if p.name.endswith(".tmp")]


# --- 10. clear messages -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "item, words",
    [
        ("hidden=[256,", ["hidden=[256,", "not valid JSON"]),
        ("tau=0.5x", ["tau=0.5x", "not valid JSON"]),
        ("lr=-", ["lr=-", "not valid JSON"]),
    ],
)
def test_10_malformed_set_values(tmp_path, capsys, item, words):
    rc, err = cli_err(
        capsys, "train", "--env", "CartPole-v1", "--steps", 10, "--set", item,
        "--run-dir", tmp_path / "r", "--no-progress",
    )  # fmt: skip
    line = one_line_error(err)
    assert rc == 2 and all(w in line for w in words)


def test_10_invalid_config_json_names_the_file(tmp_path, capsys):
    run_dir = fake_run(tmp_path)
    (run_dir / "config.json").write_text('{"dqn": {}, "env": ')
    rc, err = cli_err(capsys, "eval", "--run-dir", run_dir, "--no-progress")
    line = one_line_error(err)
    assert rc == 2 and str(run_dir / "config.json") in line and "not valid JSON" in line
    (run_dir / "config.json").write_text("[1, 2]")
    rc, err = cli_err(capsys, "train", "--resume", "--run-dir", run_dir, "--steps", 10)
    assert rc == 2 and str(run_dir / "config.json") in one_line_error(err)


def test_10_dict_observations_are_refused_with_the_reason(tmp_path, capsys):
    rc, err = cli_err(
        capsys, "train", "--env", "robotnav", "--env-set", "mode=PoseAndLocalMap2D",
        "--steps", 10, "--run-dir", tmp_path / "r", "--no-progress",
    )  # fmt: skip
    line = one_line_error(err)
    assert rc == 2 and "Dict observations" in line and "PoseAndLocalMapInline" in line


class SystemPayload:
    def __init__(self, marker: Path):
        self.cmd = f"touch {marker}"

    def __reduce__(self):
        import os

        return (os.system, (self.cmd,))


def test_10_code_in_model_pt_is_refused_without_suggesting_weights_only_false(tmp_path, capsys):
    marker = tmp_path / "pwned"
    run_dir = fake_run(tmp_path)
    torch.save({"weights": {}, "x": SystemPayload(marker)}, run_dir / "model.pt")
    rc, err = cli_err(capsys, "eval", "--run-dir", run_dir, "--no-progress")
    line = one_line_error(err)
    assert rc == 2 and "refused" in line and "model.pt" in line and "system" in line
    assert "weights_only=False" not in line and "`False`" not in line
    assert not marker.exists()


# --- 11. eval --episodes ------------------------------------------------------------------------


def test_11_eval_episodes_validated_and_non_default_counts_get_their_own_file(tmp_path, capsys):
    run_dir = fake_run(tmp_path)
    for n in ("-3", "0", "2.5"):
        with pytest.raises(SystemExit) as e:
            cli.main(["eval", "--run-dir", str(run_dir), "--episodes", n])
        assert e.value.code == 2 and "--episodes" in capsys.readouterr().err
    assert not list(run_dir.glob("eval*.json"))

    assert cli.main(["eval", "--run-dir", str(run_dir), "--no-progress"]) == 0
    default = json.loads((run_dir / "eval.json").read_text())
    assert len(default["returns"]) == 10
    assert cli.main(["eval", "--run-dir", str(run_dir), "--episodes", "5", "--no-progress"]) == 0
    assert len(json.loads((run_dir / "eval_5.json").read_text())["returns"]) == 5
    assert json.loads((run_dir / "eval.json").read_text()) == default  # not overwritten
    assert cli.main(["eval", "--run-dir", str(run_dir), "--episodes", "10", "--no-progress"]) == 0
    assert not (run_dir / "eval_10.json").exists()  # the default count is the default file
    capsys.readouterr()


# --- 14. tau < 1: Polyak every target_update steps (documented) --------------------------------


def test_14_polyak_interval_is_documented_and_is_what_runs(tmp_path, monkeypatch):
    source = inspect.getsource(config_module.DQNConfig)
    assert "once every ``target_update`` agent steps" in source
    assert "set ``target_update=1``" in source
    from dqnlib.agent import DQNAgent

    calls = []
    real = DQNAgent.sync_target
    monkeypatch.setattr(DQNAgent, "sync_target", lambda self: (calls.append(1), real(self)))
    train(
        gym.make("CartPole-v1"),
        small(tau=0.5, target_update=25),
        200,
        None,
        progress=False,
        log=lambda *_: None,
    )
    assert len(calls) == 200 // 25  # once per target_update steps, as documented


# --- kill tests: a subprocess trainer, paused at a chosen point by a test hook, then SIGKILLed ---

COMPARED = ("episode", "steps", "frames", "return", "length", "epsilon", "mean_loss")


def columns(run_dir: Path) -> list[tuple]:
    with open(run_dir / "episodes.csv", newline="") as f:
        return [tuple(r[k] for k in COMPARED) for r in csv.DictReader(f)]


_SPAWNED: list[subprocess.Popen] = []


@pytest.fixture(autouse=True)
def _no_trainer_outlives_its_test():
    """A failed assertion must not leave a paused trainer behind."""
    yield
    while _SPAWNED:
        proc = _SPAWNED.pop()
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def spawn_train(run_dir: Path, steps: int, *extra, pause: str, pause_at: int = 1):
    """``python -m dqnlib train`` on CartPole that stops at the ``pause_at``-th pass of the hook
    ``pause`` (see ``dqnlib.runs.pause_for_tests``) and waits there to be killed."""
    marker = run_dir.parent / f"{run_dir.name}.paused"
    env = {
        **os.environ,
        "DQNLIB_TEST_PAUSE": pause,
        "DQNLIB_TEST_PAUSE_AT": str(pause_at),
        "DQNLIB_TEST_PAUSE_FILE": str(marker),
    }
    args = [sys.executable, "-m", "dqnlib", "train", "--env", "CartPole-v1", "--method", "dqn"]
    args += [x for s in CLI_SETS for x in ("--set", s)]
    args += ["--steps", str(steps), "--run-dir", str(run_dir), "--no-progress", *map(str, extra)]
    proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    _SPAWNED.append(proc)
    deadline = time.monotonic() + 240  # a safety net only: the test waits for the marker
    while not marker.exists():
        if proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"trainer exited (rc {proc.returncode}) before {pause}: {err}")
        if time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"trainer never reached {pause}")
        time.sleep(0.02)
    return proc


def kill(proc) -> None:
    proc.send_signal(signal.SIGKILL)
    proc.communicate()
    assert proc.returncode == -signal.SIGKILL


def api_train(run_dir, steps, logs=None, **kw):
    return train(
        gym.make("CartPole-v1"),
        small(),
        steps,
        run_dir,
        env_config={"name": "CartPole-v1"},
        progress=False,
        log=logs.append if logs is not None else (lambda *_: None),
        **kw,
    )


def test_1_4_kill_between_replay_and_checkpoint_and_the_run_lock(tmp_path, capsys):
    run_dir = tmp_path / "run"
    every = ("--save-replay", "--checkpoint-every", 100)
    proc = spawn_train(run_dir, 600, *every, pause="replay-saved", pause_at=2)

    # 4: while it runs, a second trainer on the dir is refused, naming the pid; so is a resume.
    for args in ([], ["--resume"], ["--overwrite"]):
        rc, err = cli_err(
            capsys, "train", "--env", "CartPole-v1", "--steps", 600, "--run-dir", run_dir,
            "--no-progress", *args,
        )  # fmt: skip
        line = one_line_error(err)
        assert rc == 2 and f"pid {proc.pid}" in line and str(run_dir) in line
    with pytest.raises(RunLockedError, match=f"pid {proc.pid}"):
        api_train(run_dir, 600, resume=True)
    assert len(read_episodes(run_dir)) == len(set(r["episode"] for r in read_episodes(run_dir)))

    # 1: killed after the second checkpoint's replay was written, before its checkpoint.pt.
    kill(proc)
    first = safe_load(run_dir / "checkpoint.pt")
    assert 100 <= first["step"] < 200
    logs: list[str] = []
    api_train(run_dir, 600, logs, resume=True, save_replay=True, checkpoint_every=100)
    assert any(f"resumed at step {first['step']}" in m and "replay restored" in m for m in logs)
    api_train(tmp_path / "ref", 600, save_replay=True, checkpoint_every=100)
    assert columns(run_dir) == columns(tmp_path / "ref")  # as if never killed
    named = safe_load(run_dir / "checkpoint.pt")["replay_file"]  # None: ended mid-episode
    assert sorted(p.name for p in run_dir.glob("replay*.pt")) == ([named] if named else [])


def test_2_3_kill_before_the_first_checkpoint_restarts_cleanly(tmp_path, capsys):
    run_dir = tmp_path / "run"
    proc = spawn_train(
        run_dir, 400, "--save-replay", "--checkpoint-every", 300,
        pause="atomic-write:checkpoint.pt",
    )  # fmt: skip
    kill(proc)  # killed with the first checkpoint's temp file written, not yet renamed
    names = sorted(p.name for p in run_dir.iterdir())
    assert "checkpoint.pt" not in names and "config.json" in names
    assert [n for n in names if n.startswith(".checkpoint.pt.") and n.endswith(".tmp")]
    assert len(read_episodes(run_dir)) > 0  # the log ran ahead of any checkpoint

    # 5: a fresh start into it is refused (it holds a run), pointing at --resume.
    rc, err = cli_err(capsys, "train", "--env", "CartPole-v1", "--steps", 400, "--run-dir",
                      run_dir, "--no-progress")  # fmt: skip
    assert rc == 2 and "--resume" in one_line_error(err)

    # 2: --resume starts it over from step 0, saying so; 3: stale temp files are removed.
    args = ["train", "--env", "CartPole-v1", "--method", "dqn", "--steps", 400]
    args += [x for s in CLI_SETS for x in ("--set", s)]
    rc = cli.main(
        [*map(str, args), "--run-dir", str(run_dir), "--resume", "--save-replay",
         "--checkpoint-every", "300", "--no-progress"]
    )  # fmt: skip
    out = capsys.readouterr().out
    assert rc == 0 and "no checkpoint" in out and "from step 0" in out
    assert not [p.name for p in run_dir.iterdir() if p.name.endswith(".tmp")]
    resumes = json.loads((run_dir / "config.json").read_text())["resumes"]
    assert resumes == [{"step": 0, "replay": "restart"}]  # on record as a restart
    api_train(tmp_path / "ref", 400, save_replay=True, checkpoint_every=300)
    assert columns(run_dir) == columns(tmp_path / "ref")


def test_3_stale_temp_files_are_removed_on_start(tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    stale = [".replay.pt.abc123.tmp", ".checkpoint.pt.x1.tmp", ".model.pt.q.tmp"]
    for name in stale:
        (run_dir / name).write_bytes(b"half a file")
    (run_dir / ".eval.json.z.tmp").write_bytes(b"{")  # a killed eval's: eval holds the lock too
    api_train(run_dir, 100, overwrite=True)
    names = {p.name for p in run_dir.iterdir()}
    assert not names & {*stale, ".eval.json.z.tmp"}


# --- 5. a used dir is never silently overwritten ------------------------------------------------


def test_5_non_empty_run_dir_needs_resume_or_overwrite(tmp_path, capsys):
    run_dir = fake_run(tmp_path / "run")
    (run_dir / "eval.json").write_text('{"mean": 1.0}')
    model = (run_dir / "model.pt").read_bytes()
    args = ["train", "--env", "CartPole-v1", "--method", "dqn", "--steps", 100]
    args += [x for s in CLI_SETS for x in ("--set", s)]
    args += ["--run-dir", run_dir, "--no-progress"]
    rc, err = cli_err(capsys, *args)
    line = one_line_error(err)
    assert rc == 2 and "--resume" in line and "--overwrite" in line
    assert (run_dir / "model.pt").read_bytes() == model
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="overwrite"):
        api_train(other, 100)
    api_train(tmp_path / "empty", 10)  # an empty (or new) dir is fine
    (tmp_path / "empty2").mkdir()
    api_train(tmp_path / "empty2", 10)

    rc, err = cli_err(capsys, *args, "--overwrite")
    assert rc == 0, err
    assert not (run_dir / "eval.json").exists()  # no stale evaluation of another policy
    assert (run_dir / "model.pt").read_bytes() != model
    assert json.loads((run_dir / "config.json").read_text())["total_steps"] == 100


# --- 9 / 12. a failed resume says why and changes nothing --------------------------------------


def _used_run(run_dir: Path) -> dict[str, bytes]:
    api_train(run_dir, 1_000, save_replay=True, checkpoint_every=100, max_episodes=8)
    runs.append_episodes(run_dir / "episodes.csv", [{"episode": 8, "steps": 999}])  # ran ahead
    return {p.name: p.read_bytes() for p in run_dir.iterdir() if p.is_file()}


def test_9_12_resume_with_a_checkpoint_missing_keys(tmp_path, capsys):
    run_dir = tmp_path / "run"
    _used_run(run_dir)
    ck = safe_load(run_dir / "checkpoint.pt")
    del ck["rng"], ck["frames"]
    runs.atomic_torch_save(ck, run_dir / "checkpoint.pt")
    before = {p.name: p.read_bytes() for p in run_dir.iterdir() if p.is_file()}
    rc, err = cli_err(capsys, "train", "--resume", "--run-dir", run_dir, "--steps", 2000,
                      "--no-progress")  # fmt: skip
    line = one_line_error(err)
    assert rc == 2 and "checkpoint.pt" in line and "frames" in line and "rng" in line
    after = {p.name: p.read_bytes() for p in run_dir.iterdir() if p.is_file()}
    assert after == before  # config.json (total_steps) and episodes.csv untouched


def test_12_failed_resume_rewrites_nothing(tmp_path):
    run_dir = tmp_path / "run"
    before = _used_run(run_dir)
    for p in run_dir.glob("replay*.pt"):
        p.write_bytes(b"not a torch file")
        before[p.name] = p.read_bytes()
    with pytest.raises(CheckpointError, match="replay"):
        api_train(run_dir, 2_000, resume=True, save_replay=True)
    after = {p.name: p.read_bytes() for p in run_dir.iterdir() if p.is_file()}
    assert after == before


# --- 13. learning_starts vs a frame buffer's usable length -------------------------------------


class OneStepPixels(gym.Env):
    """Episodes of one step: a frame buffer then keeps about half its capacity sampleable."""

    observation_space = gym.spaces.Box(0, 255, (6, 6), np.uint8)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.full((6, 6), int(self.np_random.integers(200)), np.uint8), {}

    def step(self, action):
        return np.full((6, 6), 250, np.uint8), float(action), True, False, {}


def test_13_learning_starts_equal_to_buffer_size_with_short_episodes_still_learns():
    cfg = small(conv=((4, 3, 1),), hidden=(8,), buffer_size=40, learning_starts=40, batch_size=8)
    logs: list[str] = []
    env = FrameStackObservation(OneStepPixels(), 2)
    res = train(env, cfg, 200, None, progress=False, log=logs.append, overlap=False)
    losses = [e["mean_loss"] for e in res.episodes]
    assert any(np.isfinite(x) for x in losses)  # before: every mean_loss NaN, no update ever
    assert any("learning_starts" in m for m in logs)  # and it says why updates start early
    assert res.agent.updates > 0


# --- a stopped run in a fresh clone: its checkpoint.pt is gone, its committed files are not ---


def test_a_stopped_run_without_its_checkpoint_continues_from_its_committed_files(tmp_path):
    from dqnlib.agent import DQNAgent
    from dqnlib.evaluate import Validation
    from dqnlib.train import make_replay

    def val():
        return Validation(lambda: gym.make("CartPole-v1"), [11, 12], every=100, gamma=0.99)

    run_dir = tmp_path / "run"
    api_train(run_dir, 400, checkpoint_every=100, validation=val())
    (run_dir / "checkpoint.pt").unlink()  # a clone holds config.json, the logs and model.pt
    meta = json.loads((run_dir / "config.json").read_text())
    steps, frames = meta["steps_done"], meta["frames_done"]
    rows, log_text = read_episodes(run_dir), (run_dir / "episodes.csv").read_text()
    with open(run_dir / "validation.csv") as f:
        vals = list(csv.DictReader(f))
    weights = safe_load(run_dir / "model.pt")["weights"]

    cfg = small()
    env = gym.make("CartPole-v1")
    agent = DQNAgent((4,), 2, cfg)
    look = tmp_path / "look"  # a copy to look into: this resume rewrites config.json
    shutil.copytree(run_dir, look)
    run = runs.TrainingRun(
        agent, make_replay(env, cfg, agent.device), cfg, 800, look, resume=True,
        env_config={"name": "CartPole-v1"}, obs_shape=(4,), n_actions=2, window=20,
        stop_at=None, max_episodes=None, checkpoint_every=100, save_replay=False,
        log=lambda *_: None, validation=val(),
    )  # fmt: skip
    run.close()
    assert (run.step, run.frames, run.episode) == (steps, frames, len(rows))
    assert run.wall_offset == rows[-1]["wall_time"]
    for k, v in weights["final"].items():  # online = target = the final float16 weights
        assert torch.equal(agent.online.state_dict()[k], v.float())
        assert torch.equal(agent.target.state_dict()[k], v.float())
    assert not agent.optimizer.state  # a new optimizer: its moments start again
    returns = [r["return"] for r in rows]  # the brief's 20-episode rolling mean, by hand
    assert run.best_mean == pytest.approx(max(sum(returns[i - 20 : i]) / 20
                                              for i in range(20, len(returns) + 1)))  # fmt: skip
    assert run.best_val == max(float(v["mean"]) for v in vals)
    assert run.last_val == int(vals[-1]["steps"])
    assert all(torch.equal(run.best_val_weights[k], weights["best"][k]) for k in weights["best"])
    # Killed now, before its first checkpoint (config.json has no steps_done any more): the
    # next resume goes back to the same point, from its record of this one.
    assert "steps_done" not in json.loads((look / "config.json").read_text())
    again = runs.TrainingRun(
        DQNAgent((4,), 2, cfg), make_replay(env, cfg, agent.device), cfg, 800, look,
        resume=True, env_config={"name": "CartPole-v1"}, obs_shape=(4,), n_actions=2,
        window=20, stop_at=None, max_episodes=None, checkpoint_every=100, save_replay=False,
        log=lambda *_: None, validation=val(),
    )  # fmt: skip
    again.close()
    assert (again.step, again.frames, again.episode) == (steps, frames, len(rows))

    logs: list[str] = []  # the campaign's path: train on to the new budget
    api_train(run_dir, 800, logs, resume=True, checkpoint_every=100, validation=val())
    assert any("checkpoint.pt is missing: continuing at step" in m for m in logs)
    meta = json.loads((run_dir / "config.json").read_text())
    assert meta["completed"] and meta["steps_done"] == 800
    assert meta["resumes"] == [{"step": steps, "replay": "refilled", "from": "model.pt",
                                "frames": frames}]  # fmt: skip
    after = read_episodes(run_dir)
    assert [r["episode"] for r in after] == list(range(len(after)))  # the log goes on
    assert (run_dir / "episodes.csv").read_text().startswith(log_text)  # kept as it was
    assert after[len(rows)]["steps"] > steps


def test_a_stopped_run_without_checkpoint_or_final_weights_starts_over(tmp_path):
    run_dir = tmp_path / "run"
    api_train(run_dir, 200, checkpoint_every=100)
    (run_dir / "checkpoint.pt").unlink()
    blob = safe_load(run_dir / "model.pt")
    blob["weights"] = {"best": blob["weights"]["best"]}  # a finished run's slimmed model.pt
    torch.save(blob, run_dir / "model.pt")
    logs: list[str] = []
    api_train(run_dir, 300, logs, resume=True)
    assert any("no 'final' weights" in m for m in logs) and any("from step 0" in m for m in logs)
    meta = json.loads((run_dir / "config.json").read_text())
    assert meta["resumes"] == [{"step": 0, "replay": "restart"}]


def test_budget_ending_mid_episode_says_so_and_saves_no_replay(tmp_path):
    """A run whose budget ends inside an episode (CartPole: 600 steps, episodes of tens of
    steps, so the last one is cut) keeps no replay and names the budget as the reason, not
    an interruption."""
    logs: list[str] = []
    api_train(tmp_path / "run", 600, logs, save_replay=True, checkpoint_every=1_000)
    ckpt = safe_load(tmp_path / "run" / "checkpoint.pt")
    assert ckpt["step"] == 600 and ckpt["replay_file"] is None
    said = [m for m in logs if m.startswith("replay not saved")]
    assert said and "the budget ended mid-episode" in said[0] and "interrupt" not in said[0]


def test_a_run_killed_mid_way_without_its_checkpoint_goes_back_to_model_pts_step(tmp_path):
    """A machine gone mid-run: config.json never got steps_done, episodes.csv runs on past the
    last checkpoint, checkpoint.pt is lost. model.pt's 'final' weights carry the step they
    were saved at, so the resume goes back to that step (the checkpoint's own, read before it
    was lost) and drops the log rows after it."""
    from dqnlib.agent import DQNAgent
    from dqnlib.train import make_replay

    run_dir = tmp_path / "run"
    api_train(run_dir, 400, checkpoint_every=100)
    ck = safe_load(run_dir / "checkpoint.pt")
    blob = safe_load(run_dir / "model.pt")
    assert blob["final_at"] == {"step": ck["step"], "frames": ck["frames"]}
    rows = read_episodes(run_dir)
    # Turn the clock back: model.pt as at an earlier checkpoint, the log as the run went on.
    keep = [r for r in rows if r["steps"] <= 250]
    at = {k: int(keep[-1][k]) for k in ("steps", "frames")}
    blob["final_at"] = {"step": at["steps"], "frames": at["frames"]}
    torch.save(blob, run_dir / "model.pt")
    (run_dir / "checkpoint.pt").unlink()
    meta = json.loads((run_dir / "config.json").read_text())
    for k in ("completed", "stop_reason", "steps_done", "frames_done"):
        meta.pop(k, None)  # killed: _mark_completion never ran
    (run_dir / "config.json").write_text(json.dumps(meta))

    cfg = small()
    env = gym.make("CartPole-v1")
    agent = DQNAgent((4,), 2, cfg)
    run = runs.TrainingRun(
        agent, make_replay(env, cfg, agent.device), cfg, 800, run_dir, resume=True,
        env_config={"name": "CartPole-v1"}, obs_shape=(4,), n_actions=2, window=20,
        stop_at=None, max_episodes=None, checkpoint_every=100, save_replay=False,
        log=lambda *_: None,
    )  # fmt: skip
    run.close()
    assert (run.step, run.frames, run.episode) == (at["steps"], at["frames"], len(keep))
    assert [r["steps"] for r in read_episodes(run_dir)] == [r["steps"] for r in keep]
    for k, v in blob["weights"]["final"].items():
        assert torch.equal(agent.online.state_dict()[k], v.float())
    meta = json.loads((run_dir / "config.json").read_text())
    assert meta["resumes"][-1] == {"step": at["steps"], "replay": "refilled",
                                   "from": "model.pt", "frames": at["frames"]}  # fmt: skip


# --- run directories nothing can trick: links, names that escape, stale evaluations, torn logs ---
#
# test_rundir_<n>_...: case n of the probe of run directories. A run directory is a closed world:
# nothing outside it is written, removed or locked through a link, every bad file is a one-line
# error naming it, and a resume loses no logged row.


def own_files(d: Path) -> dict[str, bytes]:
    """Every regular file under ``d`` (links not followed, the lock file aside) and its bytes."""
    out = {}
    for top, _dirs, files in os.walk(d):
        for name in files:
            p = Path(top) / name
            if name != ".lock" and not p.is_symlink():
                out[str(p.relative_to(d))] = p.read_bytes()
    return out


def outside_files(tmp_path: Path) -> tuple[Path, dict[str, bytes]]:
    """A folder beside the run with files no run may touch, and their bytes."""
    out = tmp_path / "outside"
    out.mkdir()
    (out / "thesis.txt").write_text("years of work\n")
    (out / "data.npy").write_bytes(b"precious")
    return out, own_files(out)


def stopped_run(run_dir: Path, **kw) -> Path:
    """A run stopped before its budget (max_episodes=8) whose checkpoint names a saved replay."""
    api_train(run_dir, 1_000, save_replay=True, checkpoint_every=100, max_episodes=8, **kw)
    assert safe_load(run_dir / "checkpoint.pt")["replay_file"]
    return run_dir


RESUME = ("train", "--resume", "--steps", 2_000, "--no-progress")
TINY_SPEC = 'name = "tiny"\nenv = "CartPole-v1"\nsteps = 200\nmethods = ["dqn"]\nseeds = [4]\n'
TINY_SPEC += "checkpoint_every = 100\n[dqn]\nhidden = [16]\nlearning_starts = 64\nbatch_size = 16\n"


def tiny_campaign(tmp_path: Path):
    from dqnlib.campaign import parse_spec

    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY_SPEC)
    return parse_spec(spec, results=tmp_path / "results")


def test_rundir_1_a_replay_chunks_symlink_deletes_nothing_outside(tmp_path, capsys):
    from dqnlib.campaign import remove_replays

    run_dir = stopped_run(tmp_path / "run")
    outside, before = outside_files(tmp_path)
    shutil.rmtree(run_dir / "replay_chunks", ignore_errors=True)
    (run_dir / "replay_chunks").symlink_to(outside, target_is_directory=True)
    held = own_files(run_dir)
    rc, err = cli_err(capsys, *RESUME, "--run-dir", run_dir)
    line = one_line_error(err)
    assert rc == 2 and str(run_dir / "replay_chunks") in line and "symbolic link" in line
    assert own_files(outside) == before and own_files(run_dir) == held  # nothing changed
    with pytest.raises(ValueError, match="replay_chunks.*symbolic link"):
        remove_replays(run_dir)  # the campaign's clean-up of a finished run refuses it too
    assert own_files(outside) == before
    api_train(run_dir, 100, overwrite=True)  # --overwrite removes the link, not its target
    assert own_files(outside) == before and not (run_dir / "replay_chunks").is_symlink()


@pytest.mark.parametrize("name", ["episodes.csv", "checkpoint.pt", "config.json", "model.pt"])
def test_rundir_1_no_file_of_a_run_is_used_through_a_link(tmp_path, capsys, name):
    run_dir = stopped_run(tmp_path / "run")
    outside, _ = outside_files(tmp_path)
    shutil.move(run_dir / name, outside / name)
    (run_dir / name).symlink_to(outside / name)
    before, held = own_files(outside), own_files(run_dir)
    rc, err = cli_err(capsys, *RESUME, "--run-dir", run_dir)
    line = one_line_error(err)
    assert rc == 2 and str(run_dir / name) in line and "symbolic link" in line
    assert own_files(outside) == before and own_files(run_dir) == held


def test_rundir_2_a_run_dir_that_resolves_outside_its_campaign_is_refused(tmp_path):
    from dqnlib.campaign import run_one, summary

    c = tiny_campaign(tmp_path)
    (run,) = c.runs
    outside, before = outside_files(tmp_path)
    c.root.mkdir(parents=True)
    (c.root / run.name).symlink_to(outside, target_is_directory=True)
    with pytest.raises(ValueError, match=f"{run.name}.*outside"):
        run_one(c, run, log=lambda *_: None)
    with pytest.raises(ValueError, match="outside"):
        summary(c)  # --status does not list it as a run of the campaign
    assert own_files(outside) == before


def test_rundir_3_a_lock_symlink_leaves_its_target_alone(tmp_path, capsys):
    run_dir = stopped_run(tmp_path / "run")
    outside, _ = outside_files(tmp_path)
    fresh = ("train", "--env", "CartPole-v1", "--steps", 100, "--overwrite", "--no-progress")
    for target in (outside / "thesis.txt", outside / "new.txt"):  # a file, and a dangling link
        (run_dir / ".lock").unlink()
        (run_dir / ".lock").symlink_to(target)
        before = own_files(outside)
        for args in (RESUME, fresh, ("eval", "--no-progress")):
            rc, err = cli_err(capsys, *args, "--run-dir", run_dir)
            line = one_line_error(err)
            assert rc == 2 and str(run_dir / ".lock") in line and "symbolic link" in line
        with pytest.raises(ValueError, match="symbolic link"):
            runs.run_dir_is_locked(run_dir)
        assert own_files(outside) == before and not (outside / "new.txt").exists()


def test_rundir_4_eval_refuses_a_run_a_trainer_holds(tmp_path, capsys):
    run_dir = tmp_path / "run"
    proc = spawn_train(run_dir, 600, "--checkpoint-every", 100, pause="atomic-write:model.pt",
                       pause_at=2)  # fmt: skip
    assert (run_dir / "model.pt").exists()  # the first checkpoint's
    rc, err = cli_err(capsys, "eval", "--run-dir", run_dir, "--no-progress")
    line = one_line_error(err)
    assert rc == 2 and f"pid {proc.pid}" in line and str(run_dir) in line
    assert not list(run_dir.glob("eval*.json"))
    kill(proc)


def test_rundir_4_eval_json_records_its_policy_and_a_stale_one_is_redone(tmp_path, capsys):
    from dqnlib.campaign import run_one, run_state

    c = tiny_campaign(tmp_path)
    (run,) = c.runs
    assert run_one(c, run, log=lambda *_: None) == "done"
    d = c.run_dir(run)
    blob = safe_load(d / "model.pt")
    rec = json.loads((d / "eval.json").read_text())["evaluated"]
    assert rec["step"] == blob["final_at"]["step"] == 200 and set(rec["sha256"]) == {"best"}
    assert run_state(c, run)[0] == "done"
    rc = cli.main(["eval", "--run-dir", str(d), "--which", "final", "--out", "ev_final.json",
                   "--no-progress"])  # fmt: skip
    assert rc == 0
    capsys.readouterr()
    cli_rec = json.loads((d / "ev_final.json").read_text())["evaluated"]
    assert set(cli_rec["sha256"]) == {"final"} and cli_rec["step"] == 200
    # model.pt now holds another 'best' (a later policy): the evaluation is stale, redone
    w = blob["weights"]["best"]
    k = next(iter(w))
    w[k] = w[k] + 1
    torch.save(blob, d / "model.pt")
    state, detail = run_state(c, run)
    assert state == "evaluate" and "eval.json" in detail and "stale" in detail
    logs: list[str] = []
    assert run_one(c, run, log=logs.append) == "done"
    assert any("test evaluation" in m for m in logs)
    new = json.loads((d / "eval.json").read_text())
    assert new["evaluated"]["sha256"] != rec["sha256"] and run_state(c, run)[0] == "done"
    del new["evaluated"]  # an evaluation written before the record existed: taken as matching
    (d / "eval.json").write_text(json.dumps(new))
    assert run_state(c, run)[0] == "done"


@pytest.mark.parametrize("cut", ["emptied", "header only", "missing", "torn", "renumbered"])
def test_rundir_5_a_short_or_torn_episode_log_is_refused_with_its_rows(tmp_path, capsys, cut):
    run_dir = stopped_run(tmp_path / "run")  # 8 episodes in the log and the checkpoint
    path = run_dir / "episodes.csv"
    lines = path.read_bytes().split(b"\r\n")
    if cut == "emptied":
        path.write_bytes(b"")
    elif cut == "header only":
        path.write_bytes(lines[0] + b"\r\n")
    elif cut == "missing":
        path.unlink()
    elif cut == "torn":  # rows of episodes 0-2 whole, 3 cut short, 4-7 gone
        path.write_bytes(b"\r\n".join(lines[:4]) + b"\r\n" + lines[4][:4])
    else:  # a row lost in the middle (episode 5's)
        path.write_bytes(b"\r\n".join(lines[:6] + lines[7:]))
    before = own_files(run_dir)
    rc, err = cli_err(capsys, *RESUME, "--run-dir", run_dir)
    line = one_line_error(err)
    missing = {"torn": "3-7", "renumbered": "5-7"}.get(cut, "0-7")
    assert rc == 2 and str(path) in line and f"episodes {missing}" in line, line
    assert own_files(run_dir) == before


def test_rundir_6_a_lost_replay_file_is_an_error_unless_an_inexact_resume_is_allowed(
    tmp_path, capsys
):
    run_dir = stopped_run(tmp_path / "run")
    name = safe_load(run_dir / "checkpoint.pt")["replay_file"]
    (run_dir / name).unlink()
    before = own_files(run_dir)
    rc, err = cli_err(capsys, *RESUME, "--save-replay", "--run-dir", run_dir)
    line = one_line_error(err)
    assert rc == 2 and str(run_dir / name) in line and "--allow-inexact-resume" in line
    assert own_files(run_dir) == before
    args = (*RESUME, "--save-replay", "--allow-inexact-resume", "--run-dir", run_dir)
    assert cli.main([str(a) for a in args]) == 0
    assert "refilling" in capsys.readouterr().out
    meta = json.loads((run_dir / "config.json").read_text())
    assert meta["completed"] and meta["resumes"][-1]["replay"] == "refilled"


def test_rundir_6_a_finished_runs_removed_replay_refills_without_the_flag(tmp_path):
    """The campaign removes a finished run's replay; a larger budget later refills it."""
    run_dir = stopped_run(tmp_path / "run")
    meta = json.loads((run_dir / "config.json").read_text())
    meta["completed"] = True  # as a run that ended at its budget on an episode's end
    (run_dir / "config.json").write_text(json.dumps(meta))
    for p in run_dir.glob("replay*.pt"):
        p.unlink()
    logs: list[str] = []
    api_train(run_dir, 1_500, logs, resume=True, save_replay=True, checkpoint_every=100)
    assert any("refilling" in m for m in logs)


def test_rundir_7_an_empty_replay_chunk_is_a_one_line_error(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(runs.replay_state, "CHUNK_BYTES", 4096)
    run_dir = stopped_run(tmp_path / "run")
    chunk = sorted((run_dir / "replay_chunks").iterdir())[0]
    chunk.write_bytes(b"")
    before = own_files(run_dir)
    rc, err = cli_err(capsys, *RESUME, "--run-dir", run_dir)
    line = one_line_error(err)
    assert rc == 2 and chunk.name in line
    assert own_files(run_dir) == before


def test_rundir_7_a_replay_larger_than_memory_is_refused_before_allocating(tmp_path, capsys):
    rc, err = cli_err(capsys, "train", "--env", "CartPole-v1", "--steps", 10, "--set",
                      "buffer_size=100000000000", "--run-dir", tmp_path / "r",
                      "--no-progress")  # fmt: skip
    line = one_line_error(err)
    assert rc == 2 and "buffer_size" in line and "TiB" in line and "memory" in line
    assert not (tmp_path / "r").exists()


def test_rundir_7_a_replay_file_claiming_a_huge_array_is_refused(tmp_path):
    for shape, dtype in (([10**12, 4], "<f4"), ([-3], "<f4"), (["x"], "<f4"), ([4], "|O")):
        tree = {"obs": {"__chunks__": ["a.npy"], "dtype": dtype, "shape": shape}, "pos": 0}
        runs.atomic_torch_save(runs.to_torch_tree(tree), tmp_path / "replay-1.pt")
        with pytest.raises(CheckpointError, match="replay-1.pt.*'obs'") as e:
            runs.load_replay_state(tmp_path, "replay-1.pt")
        assert "\n" not in str(e.value)


def _validated_run(run_dir: Path):
    from dqnlib.evaluate import Validation

    val = Validation(lambda: gym.make("CartPole-v1"), [11], every=50, gamma=0.99)
    stopped_run(run_dir, validation=val)
    runs.append_episodes(run_dir / "episodes.csv", [{"episode": 8, "steps": 999}])  # ran ahead
    return val


@pytest.mark.parametrize("name", ["episodes.csv", "validation.csv"])
@pytest.mark.parametrize("garbage", [bytes(range(256)) * 3, b"hello,world\r\nfoo,bar\r\n"])
def test_rundir_8_a_garbage_log_is_refused_naming_it_and_nothing_is_cut(tmp_path, name, garbage):
    run_dir = tmp_path / "run"
    val = _validated_run(run_dir)
    (run_dir / name).write_bytes(garbage)
    before = own_files(run_dir)
    with pytest.raises(ValueError) as e:
        api_train(run_dir, 2_000, resume=True, save_replay=True, validation=val)
    assert str(run_dir / name) in str(e.value) and "\n" not in str(e.value)
    assert own_files(run_dir) == before  # the other log is not cut before this one loads


def test_rundir_8_a_full_disk_on_the_log_append_names_the_file(tmp_path, monkeypatch, capsys):
    real_fsync = os.fsync

    def full_disk(fd):
        if os.readlink(f"/proc/self/fd/{fd}").endswith("/episodes.csv"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_fsync(fd)

    monkeypatch.setattr(os, "fsync", full_disk)
    run_dir = tmp_path / "run"
    args = ["train", "--env", "CartPole-v1", "--method", "dqn", "--steps", 200]
    args += [x for s in CLI_SETS for x in ("--set", s)]
    rc, err = cli_err(capsys, *args, "--run-dir", run_dir, "--no-progress")
    line = one_line_error(err)
    assert rc == 2 and str(run_dir / "episodes.csv") in line and "No space left" in line


def test_rundir_8_a_dangling_log_symlink_under_overwrite_writes_nothing_through_it(
    tmp_path, capsys
):
    run_dir = fake_run(tmp_path / "run")
    outside, before = outside_files(tmp_path)
    (run_dir / "episodes.csv").symlink_to(outside / "log.csv")  # dangling
    args = ["train", "--env", "CartPole-v1", "--method", "dqn", "--steps", 100]
    args += [x for s in CLI_SETS for x in ("--set", s)]
    rc, err = cli_err(capsys, *args, "--run-dir", run_dir, "--overwrite", "--no-progress")
    assert rc == 0, err
    assert own_files(outside) == before and not (outside / "log.csv").exists()
    assert not (run_dir / "episodes.csv").is_symlink() and read_episodes(run_dir)


def test_rundir_9_plot_of_an_empty_log_fails_with_a_message(tmp_path, capsys):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "episodes.csv").write_text(",".join(runs.EPISODE_FIELDS) + "\r\n")
    rc, err = cli_err(capsys, "plot", "--run-dir", run_dir, "--out", tmp_path / "c.png")
    line = one_line_error(err)
    assert rc == 2 and str(run_dir / "episodes.csv") in line and "no episodes" in line
    assert not (tmp_path / "c.png").exists()


def test_rundir_9_stale_eval_temp_files_are_removed_with_the_others(tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    stale = [".eval.json.z.tmp", ".eval_100.json.k2.tmp", ".checkpoint.pt.x1.tmp"]
    for name in stale:
        (run_dir / name).write_bytes(b"{")
    (run_dir / "notes.tmp").write_text("mine")  # not a file of the run's: kept
    api_train(run_dir, 100, overwrite=True)
    names = {p.name for p in run_dir.iterdir()}
    assert not names & set(stale) and "notes.tmp" in names


def test_rundir_9_a_pickled_chunk_is_refused_without_numpys_advice(tmp_path, monkeypatch):
    from dqnlib.replay import ReplayBuffer

    monkeypatch.setattr(runs.replay_state, "CHUNK_BYTES", 256)
    buf = ReplayBuffer(100, (4,), seed=0)
    for t in range(50):
        buf.add([t] * 4, 0, 1.0, [t + 1] * 4, False, False)
    runs.save_replay_state(buf.state_dict(copy=False), tmp_path, "replay-1.pt")
    victim = sorted((tmp_path / "replay_chunks").iterdir())[0]
    np.save(victim, np.array([SystemPayload(tmp_path / "pwned")], dtype=object), allow_pickle=True)
    with pytest.raises(CheckpointError) as e:
        runs.load_replay_state(tmp_path, "replay-1.pt")
    assert victim.name in str(e.value) and "allow_pickle" not in str(e.value)
    assert not (tmp_path / "pwned").exists()


def test_rundir_9_resume_of_a_dir_without_config_json_says_how_to_start_afresh(tmp_path, capsys):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "episodes.csv").write_text("episode,steps\r\n0,10\r\n")  # killed that early
    rc, err = cli_err(capsys, *RESUME, "--run-dir", run_dir)
    line = one_line_error(err)
    assert rc == 2 and str(run_dir / "config.json") in line and "--overwrite" in line


def test_rundir_9_train_run_deletes_eval_files_only_under_the_run_lock(tmp_path):
    from dqnlib.campaign import train_run

    c = tiny_campaign(tmp_path)
    (run,) = c.runs
    d = c.run_dir(run)
    d.mkdir(parents=True)
    (d / "eval.json").write_text('{"mean": 1.0}')  # another worker's, being written now
    holder = subprocess.Popen(
        [sys.executable, "-c", "import time; from dqnlib.runs import lock_run_dir; "
         f"lock_run_dir({str(d)!r}); print('held', flush=True); time.sleep(60)"],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(RunLockedError):
            train_run(c, run, log=lambda *_: None)
        assert (d / "eval.json").exists()
    finally:
        holder.kill()
        holder.wait()
