"""Tests of the runner: atomic files, checkpoint/resume, Ctrl-C, safe loading, reproducibility,
early stops and the command line.

Runs are tiny CartPole budgets (a few hundred agent steps) with a small MLP.
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from tiny_envs import pixels_env

from dqnlib import __main__ as cli
from dqnlib.agent import DQNAgent, linear_epsilon
from dqnlib.config import preset
from dqnlib.networks import MLPQNet
from dqnlib.runs import (
    CheckpointError,
    atomic_torch_save,
    atomic_write_bytes,
    load_into,
    load_json,
    load_policy,
    read_episodes,
    safe_load,
    save_json,
    save_model,
)
from dqnlib.train import episode_seed, train

ENV = {"name": "CartPole-v1"}


def small(**overrides):
    """A config that trains from step 64 on, fast enough for a few hundred steps."""
    base = dict(
        hidden=(16,),
        buffer_size=2_000,
        learning_starts=64,
        batch_size=32,
        train_every=4,
        target_update=100,
        eps_decay_steps=500,
        eps_end=0.05,
        lr=1e-3,
        seed=3,
    )
    return preset("dqn", **{**base, **overrides})


def run(run_dir, steps, cfg=None, env=None, logs=None, **kw):
    return train(
        env if env is not None else gym.make("CartPole-v1"),
        cfg if cfg is not None else small(),
        steps,
        run_dir,
        env_config=ENV,
        progress=False,
        log=(logs.append if logs is not None else (lambda *_: None)),
        **kw,
    )


def temp_files(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir() if p.name.endswith(".tmp"))


# --- atomic writes -----------------------------------------------------------------------------


def test_atomic_write_keeps_old_file_if_replace_fails(tmp_path, monkeypatch):
    target = tmp_path / "checkpoint.pt"
    atomic_torch_save({"step": 1, "w": torch.ones(3)}, target)

    def crash(*_args):
        raise OSError("simulated crash before the rename")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="simulated crash"):
        atomic_torch_save({"step": 2, "w": torch.zeros(3)}, target)
    monkeypatch.undo()
    old = safe_load(target)
    assert old["step"] == 1 and torch.equal(old["w"], torch.ones(3))
    assert temp_files(tmp_path) == []


@pytest.mark.parametrize("error", [OSError("disk full"), KeyboardInterrupt()])
def test_atomic_write_survives_crash_mid_write(tmp_path, monkeypatch, error):
    target = tmp_path / "model.bin"
    old_bytes = b"old contents " * 100
    atomic_write_bytes(target, old_bytes)
    real_fdopen = os.fdopen

    class HalfWriter:
        """Writes half of the data to the temp file, then fails (a crash mid-write)."""

        def __init__(self, fd, mode):
            self.f = real_fdopen(fd, mode)

        def write(self, data):
            self.f.write(data[: len(data) // 2])
            self.f.flush()
            raise error

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

    monkeypatch.setattr(os, "fdopen", HalfWriter)
    with pytest.raises(type(error)):
        atomic_write_bytes(target, b"new contents " * 1000)
    monkeypatch.undo()
    assert target.read_bytes() == old_bytes  # the old file, whole
    assert temp_files(tmp_path) == []  # and no half-written temp file left behind
    # The next write works and leaves nothing behind either.
    atomic_write_bytes(target, b"fresh")
    assert target.read_bytes() == b"fresh" and temp_files(tmp_path) == []


# --- resume ------------------------------------------------------------------------------------

N = 400


def test_resume_continues_steps_episodes_and_epsilon(tmp_path):
    cfg = small()
    first = run(tmp_path, N, cfg)
    assert first.stop_reason == "budget" and first.steps == N
    ck = safe_load(tmp_path / "checkpoint.pt")
    assert ck["step"] == N  # the budget-end checkpoint is at step N exactly
    assert ck["episode"] == len(first.episodes)  # finished episodes only
    n_first = len(first.episodes)
    updates_first = ck["agent"]["updates"]
    # The update of step t runs while the env steps it, so it sees the t - 1 transitions
    # before it: updates at steps 68, 72, ..., 400 (at step 64 only 63 of the 64
    # learning_starts are stored; train_every 4): 84 of them.
    assert updates_first == (N - 68) // 4 + 1 == 84

    logs: list[str] = []
    second = run(tmp_path, 2 * N, cfg, logs=logs, resume=True)
    assert second.stop_reason == "budget" and second.steps == 2 * N
    assert any(f"resumed at step {N}, episode {n_first}" in m for m in logs)
    ck2 = safe_load(tmp_path / "checkpoint.pt")
    assert ck2["step"] == 2 * N

    rows = read_episodes(tmp_path)
    assert [r["steps"] for r in rows] == [e["steps"] for e in second.episodes]
    assert [int(r["episode"]) for r in rows] == list(range(len(rows)))  # no gap, no duplicate
    steps = [int(r["steps"]) for r in rows]
    assert all(a < b for a, b in zip(steps, steps[1:], strict=False))  # strictly increasing
    assert len(rows) > n_first  # the resumed run added episodes
    # Episodes are back to back, except where the resume dropped the unfinished episode:
    # the first resumed episode starts at step N.
    for i, r in enumerate(rows):
        start = int(r["steps"]) - int(r["length"])
        if i == 0:
            assert start == 0
        elif i == n_first:
            assert start == N
        else:
            assert start == int(rows[i - 1]["steps"])
    # epsilon continues the schedule: the logged epsilon is that of the episode's last step
    # (agent step steps - 1), for the first and the resumed episodes alike.
    for r in rows:
        expected = linear_epsilon(
            int(r["steps"]) - 1, cfg.eps_start, cfg.eps_end, cfg.eps_decay_steps
        )
        assert r["epsilon"] == pytest.approx(expected, abs=1e-12)
    # Replay was not saved: the resumed run refilled 64 transitions first, so its updates are
    # at steps 468, 472, ..., 800: 84 more.
    assert ck2["agent"]["updates"] == updates_first + (2 * N - (N + 68)) // 4 + 1 == 168
    # config.json keeps the resume on record: not exact (the replay was refilled)
    assert load_json(tmp_path / "config.json")["resumes"] == [{"step": N, "replay": "refilled"}]


def test_gradient_steps_take_that_many_updates_each_on_its_own_batch(tmp_path, monkeypatch):
    # gradient_steps 2: at each of the 84 update decisions of 400 steps (the count worked out
    # in the resume test above) two updates, each on a fresh sample: 168 updates, and the two
    # batches of a decision differ.
    seen: list[np.ndarray] = []
    update = DQNAgent.update

    def spy(self, batch):
        seen.append(np.asarray(batch.obs).copy())
        return update(self, batch)

    monkeypatch.setattr(DQNAgent, "update", spy)
    run(tmp_path, 400, small(gradient_steps=2))
    ck = safe_load(tmp_path / "checkpoint.pt")
    assert ck["agent"]["updates"] == len(seen) == 2 * 84
    assert all(not np.array_equal(a, b) for a, b in zip(seen[::2], seen[1::2], strict=True))


def test_the_learning_rate_decays_linearly_and_a_resume_continues_it(tmp_path):
    # lr 1e-3 -> 1e-4 over 2N = 800 agent steps. An update uses the rate of the decision it
    # runs beside, whose epsilon is that of step index t = steps done so far (0-based), like
    # epsilon's. The first run's last update is at t = N - 1 = 399:
    # 1e-3 + (1e-4 - 1e-3) * 399 / 800 = 5.51125e-4; the resumed run's last at t = 799:
    # 1e-3 - 9e-4 * 799 / 800 = 1.01125e-4.
    cfg = small(lr=1e-3, lr_end=1e-4, lr_decay_steps=2 * N)
    run(tmp_path, N, cfg)
    groups = safe_load(tmp_path / "checkpoint.pt")["agent"]["optimizer"]["param_groups"]
    assert [g["lr"] for g in groups] == [pytest.approx(5.51125e-4, rel=1e-12)]
    second = run(tmp_path, 2 * N, cfg, resume=True)
    lrs = [g["lr"] for g in second.agent.optimizer.param_groups]
    assert lrs == [pytest.approx(1.01125e-4, rel=1e-12)]
    agent = second.agent
    assert [agent.learning_rate(t) for t in (0, 200, 800, 5000)] == pytest.approx(
        [1e-3, 7.75e-4, 1e-4, 1e-4]
    )
    # without lr_end the rate stays lr
    const = DQNAgent((4,), 2, small(lr=3e-4))
    const.set_step(10_000)
    assert const.learning_rate(10_000) == 3e-4
    assert const.optimizer.param_groups[0]["lr"] == 3e-4


def test_n_step_returns_train_and_resume(tmp_path):
    # an extra beyond the brief: 3-step targets through the same loop; the run trains, its
    # losses are finite, and the config round-trips with the run
    cfg = small(n_step=3)
    first = run(tmp_path, N, cfg)
    assert first.stop_reason == "budget"
    assert load_json(tmp_path / "config.json")["dqn"]["n_step"] == 3
    second = run(tmp_path, N + 100, cfg, resume=True)
    assert second.steps == N + 100 and second.agent.config.n_step == 3
    losses = [float(r["mean_loss"]) for r in read_episodes(tmp_path) if r["mean_loss"] != ""]
    assert losses and all(np.isfinite(x) for x in losses if x == x)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"lr_end": 0.0, "lr_decay_steps": 10}, r"lr_end=0.0 is out of range: must be a finite"),
        ({"lr_end": "low", "lr_decay_steps": 10}, r"lr_end='low' is not allowed"),
        ({"lr_end": 1e-5}, r"lr_decay_steps=0 is out of range: must be >= 1 when lr_end is set"),
        ({"lr_decay_steps": -1}, r"lr_decay_steps=-1 is out of range"),
        ({"lr_end": 1e-5, "lr_decay_steps": 2.5}, r"lr_decay_steps=2.5 is not allowed"),
    ],
)
def test_a_bad_learning_rate_schedule_names_the_value(kwargs, message):
    from dqnlib.config import DQNConfig

    with pytest.raises(ValueError, match=message):
        DQNConfig(**kwargs)


def test_resume_refuses_a_different_config_or_no_checkpoint(tmp_path):
    run(tmp_path / "a", 100)
    with pytest.raises(ValueError, match=r"config differs .*\['lr'\]"):
        run(tmp_path / "a", 200, small(lr=5e-4), resume=True)
    with pytest.raises(CheckpointError, match="nothing to resume"):
        run(tmp_path / "b", 200, resume=True)
    with pytest.raises(FileExistsError, match="resume=True"):
        run(tmp_path / "a", 200)  # a new run into a used directory


class InterruptAt(gym.Wrapper):
    """Raises KeyboardInterrupt on the env step after ``k`` successful ones (a Ctrl-C)."""

    def __init__(self, env, k):
        super().__init__(env)
        self.k = k
        self.calls = 0

    def step(self, action):
        if self.calls == self.k:
            raise KeyboardInterrupt
        self.calls += 1
        return self.env.step(action)


def test_ctrl_c_saves_a_checkpoint_and_returns(tmp_path):
    k = 150
    logs: list[str] = []
    res = run(tmp_path, 1_000, env=InterruptAt(gym.make("CartPole-v1"), k), logs=logs)
    assert res.stop_reason == "interrupted"  # returned, no exception
    assert res.steps == k
    ck = safe_load(tmp_path / "checkpoint.pt")
    assert ck["step"] == k
    assert ck["episode"] == len(res.episodes) == len(read_episodes(tmp_path))
    assert ck["replay_saved"] is False
    assert (tmp_path / "model.pt").exists()
    assert any(f"interrupted at step {k}" in m for m in logs)
    # A budget below the steps done is refused, naming both, and changes nothing.
    before = {f.name: f.read_bytes() for f in tmp_path.iterdir() if f.is_file()}
    with pytest.raises(ValueError, match=f"total_steps={k - 1} .* below the {k} steps"):
        run(tmp_path, k - 1, resume=True)
    assert {f.name: f.read_bytes() for f in tmp_path.iterdir() if f.is_file()} == before
    # The run can go on from there.
    res2 = run(tmp_path, k + 100, resume=True)
    assert res2.stop_reason == "budget" and res2.steps == k + 100


class CrashAfterUncheckpointedEpisode(gym.Wrapper):
    """Raises RuntimeError (a crash) in the first step after an episode that was logged to
    episodes.csv but is not in the checkpoint yet."""

    def __init__(self, env, run_dir: Path):
        super().__init__(env)
        self.run_dir = run_dir
        self.armed = False

    def reset(self, **kwargs):
        ckpt = self.run_dir / "checkpoint.pt"
        if ckpt.exists() and len(read_episodes(self.run_dir)) > safe_load(ckpt)["episode"]:
            self.armed = True
        return self.env.reset(**kwargs)

    def step(self, action):
        if self.armed:
            raise RuntimeError("simulated crash")
        return self.env.step(action)


def test_crash_keeps_checkpoint_and_resume_drops_unsaved_episodes(tmp_path):
    logs: list[str] = []
    env = CrashAfterUncheckpointedEpisode(gym.make("CartPole-v1"), tmp_path)
    with pytest.raises(RuntimeError, match="simulated crash"):
        run(tmp_path, 2_000, env=env, logs=logs, checkpoint_every=100)
    ck = safe_load(tmp_path / "checkpoint.pt")
    before = read_episodes(tmp_path)
    assert ck["step"] >= 100 and len(before) > ck["episode"]  # the log ran ahead of the checkpoint
    assert any(f"the checkpoint of step {ck['step']} is kept" in m for m in logs)

    res = run(tmp_path, ck["step"] + 200, resume=True)
    rows = read_episodes(tmp_path)
    assert [int(r["episode"]) for r in rows] == list(range(len(rows)))  # no duplicate episode
    n = ck["episode"]
    assert [r["steps"] for r in rows[:n]] == [r["steps"] for r in before[:n]]
    assert int(rows[n]["steps"] - rows[n]["length"]) == ck["step"]  # redone from the checkpoint
    assert res.steps == ck["step"] + 200 and len(res.episodes) == len(rows)


# --- replay saved with the checkpoint (frame stacks) -------------------------------------------


PIXEL_CFG = dict(conv=((4, 3, 1),), hidden=(8,), learning_starts=16, batch_size=8, seed=1)


@pytest.mark.parametrize("budget, saved", [(28, True), (30, False)])
def test_resume_with_saved_frame_replay(tmp_path, budget, saved):
    # 28 = 4 episodes of 7: the run ends at an episode boundary, so replay is saved and restored.
    # 30 ends 2 steps into an episode: a frame buffer holding half an episode could not take the
    # resumed run's new episode, so it is not saved (and the resume refills it).
    cfg = small(**PIXEL_CFG)
    run(tmp_path, budget, cfg, env=pixels_env(), save_replay=True)
    ck = safe_load(tmp_path / "checkpoint.pt")
    assert ck["replay_saved"] is saved
    logs: list[str] = []
    res = run(tmp_path, 60, cfg, env=pixels_env(), save_replay=True, logs=logs, resume=True)
    assert res.steps == 60
    restored = any("replay restored (28)" in m for m in logs)
    assert restored is saved
    kind = "restored" if saved else "refilled"
    assert load_json(tmp_path / "config.json")["resumes"] == [{"step": budget, "replay": kind}]


# --- safe loading ------------------------------------------------------------------------------


class Payload:
    """Unpickling this runs ``open(marker, "w")``: code in a checkpoint."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_safe_load_refuses_code(tmp_path):
    marker = tmp_path / "pwned"
    evil = tmp_path / "checkpoint.pt"
    torch.save({"agent": {"w": torch.zeros(2)}, "x": Payload(marker)}, evil)
    with pytest.raises(CheckpointError) as e:
        safe_load(evil)
    assert str(evil) in str(e.value) and "refused" in str(e.value)
    assert not marker.exists()  # nothing ran

    # Control: an unsafe load of the same file does run the payload.
    control = torch.load(evil, weights_only=False)
    assert marker.exists()
    control["x"].close()


def test_load_into_names_the_file_on_shape_mismatch(tmp_path):
    cfg64 = small(hidden=(64,))
    net64 = MLPQNet(4, 2, hidden=(64,))
    path = tmp_path / "model.pt"
    weights = {k: v.half() for k, v in net64.state_dict().items()}
    save_model(path, (4,), 2, cfg64, {"best": weights, "final": weights})
    assert load_policy(path, "best", device="cpu").net.head[0].out_features == 64

    with pytest.raises(CheckpointError) as e:
        load_into(MLPQNet(4, 2, hidden=(32,)), safe_load(path)["weights"]["best"], path)
    msg = str(e.value)
    assert str(path) in msg and "do not fit" in msg and "size mismatch" in msg
    with pytest.raises(CheckpointError, match="no policy 'latest'"):
        load_policy(path, "latest")


def test_resume_with_mismatched_checkpoint_names_the_file(tmp_path):
    run(tmp_path / "a", 100, small(hidden=(16,)))
    run(tmp_path / "b", 100, small(hidden=(8,)))
    shutil.copy(tmp_path / "b" / "checkpoint.pt", tmp_path / "a" / "checkpoint.pt")
    with pytest.raises(CheckpointError) as e:
        run(tmp_path / "a", 200, small(hidden=(16,)), resume=True)
    assert str(tmp_path / "a" / "checkpoint.pt") in str(e.value)
    assert "do not fit" in str(e.value)


def _valid_torch_bytes() -> bytes:
    buf = io.BytesIO()
    torch.save({"w": torch.arange(100.0)}, buf)
    return buf.getvalue()


@pytest.mark.parametrize(
    "content",
    [
        pytest.param(np.random.default_rng(0).bytes(4096), id="random-bytes"),
        pytest.param(b"\x80\x02" + np.random.default_rng(1).bytes(512), id="random-pickle"),
        pytest.param(b"hello world", id="text"),
        pytest.param(b"", id="empty"),
        pytest.param(_valid_torch_bytes()[:300], id="truncated"),
    ],
)
def test_corrupt_file_gives_checkpoint_error_naming_it(tmp_path, content):
    path = tmp_path / "checkpoint.pt"
    path.write_bytes(content)
    with pytest.raises(CheckpointError) as e:
        safe_load(path)
    assert str(path) in str(e.value) and "corrupt" in str(e.value)
    (tmp_path / "model.pt").write_bytes(content)
    with pytest.raises(CheckpointError, match="model.pt"):
        load_policy(tmp_path)


def test_missing_file_gives_checkpoint_error(tmp_path):
    with pytest.raises(CheckpointError, match="no such file"):
        safe_load(tmp_path / "nope.pt")


# --- reproducibility ---------------------------------------------------------------------------

COMPARED = ("episode", "steps", "frames", "return", "length", "epsilon", "mean_loss")


def _columns(run_dir: Path) -> list[tuple]:
    with open(run_dir / "episodes.csv", newline="") as f:
        return [tuple(r[k] for k in COMPARED) for r in csv.DictReader(f)]


def test_same_seed_same_episodes(tmp_path):
    a = run(tmp_path / "a", 500)
    run(tmp_path / "b", 500)
    assert len(a.episodes) > 5
    assert _columns(tmp_path / "a") == _columns(tmp_path / "b")  # text identical, not just close
    wa = safe_load(tmp_path / "a" / "checkpoint.pt")["agent"]["online"]
    wb = safe_load(tmp_path / "b" / "checkpoint.pt")["agent"]["online"]
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    run(tmp_path / "c", 500, small(seed=4))
    assert _columns(tmp_path / "c") != _columns(tmp_path / "a")  # the seed matters
    assert episode_seed(3, 2) != episode_seed(4, 2)


# --- early stops -------------------------------------------------------------------------------


def test_stop_at_goal_and_max_episodes(tmp_path):
    res = run(tmp_path / "goal", 5_000, stop_at=-1.0, window=3)  # any 3 episodes beat -1
    assert res.stop_reason.startswith("goal: mean of last 3 returns")
    assert len(res.episodes) == 3 and res.steps == res.episodes[-1]["steps"]
    assert safe_load(tmp_path / "goal" / "checkpoint.pt")["episode"] == 3

    res = run(tmp_path / "max", 5_000, max_episodes=2)
    assert res.stop_reason == "max_episodes (2)" and len(res.episodes) == 2


class NaNReward(gym.RewardWrapper):
    def reward(self, reward):
        return float("nan")


def test_non_finite_loss_stops_with_a_clear_reason(tmp_path):
    logs: list[str] = []
    res = run(tmp_path, 1_000, env=NaNReward(gym.make("CartPole-v1")), logs=logs)
    # The first update is at step 68: the update of step t sees the t - 1 transitions stored
    # before it, 64 (learning_starts) are there from step 65, and train_every is 4. Its TD
    # targets are NaN; step 68 itself is not completed.
    assert res.stop_reason == "non-finite loss (nan) at step 68"
    assert res.steps == 67
    assert any("non-finite loss" in m for m in logs)
    assert not (tmp_path / "checkpoint.pt").exists()  # no checkpoint of a broken agent


def test_non_finite_loss_from_update(tmp_path, monkeypatch):
    monkeypatch.setattr(DQNAgent, "update", lambda self, batch: float("inf"))
    res = run(tmp_path, 1_000, small(learning_starts=100, train_every=1))
    assert res.stop_reason == "non-finite loss (inf) at step 101"  # 100 stored before it


# --- command line ------------------------------------------------------------------------------


def _cli(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "dqnlib", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )


def test_cli_train_then_eval(tmp_path):
    run_dir = tmp_path / "run"
    sets = ["learning_starts=64", "batch_size=32", "buffer_size=1000", "hidden=[16]", "seed=1"]
    args = ["train", "--env", "CartPole-v1", "--method", "double", "--steps", "300"]
    for s in sets:
        args += ["--set", s]
    out = _cli(*args, "--run-dir", str(run_dir), "--no-progress", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["stop_reason"] == "budget" and summary["steps"] == 300
    for name in ("config.json", "episodes.csv", "checkpoint.pt", "model.pt"):
        assert (run_dir / name).is_file(), name
    saved = json.loads((run_dir / "config.json").read_text())
    assert saved["env"] == {"name": "CartPole-v1"}
    assert saved["dqn"]["double"] is True and saved["dqn"]["hidden"] == [16]

    out = _cli("eval", "--run-dir", str(run_dir), "--no-progress", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    ev = json.loads((run_dir / "eval.json").read_text())
    assert len(ev["returns"]) == 10 and len(ev["seeds"]) == 10 and ev["policy"] == "best"
    assert ev["mean"] == pytest.approx(np.mean(ev["returns"]))

    # Resume from the CLI: the saved config is used; no note about ignored flags.
    out = _cli("train", "--run-dir", str(run_dir), "--resume", "--steps", "350", "--no-progress",
               cwd=tmp_path)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "note:" not in out.stdout
    assert json.loads(out.stdout.strip().splitlines()[-1])["steps"] == 350


@pytest.mark.parametrize("sub", [None, "train", "eval", "plot"])
def test_cli_help(sub, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main([sub, "--help"] if sub else ["--help"])
    assert e.value.code == 0
    assert "usage: python -m dqnlib" in capsys.readouterr().out


def test_cli_help_describes_itself_in_a_whole_sentence(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "drive the same functions as the notebooks." in text


def test_cli_bad_value_names_the_field(tmp_path, capsys):
    rc = cli.main(
        ["train", "--env", "CartPole-v1", "--steps", "10", "--set", "gamma=2",
         "--run-dir", str(tmp_path / "r"), "--no-progress"]
    )  # fmt: skip
    assert rc != 0
    err = capsys.readouterr().err
    assert "gamma=2" in err and "[0, 1]" in err
    assert not (tmp_path / "r").exists()  # nothing written for a rejected config


def test_cli_eval_out_must_stay_inside_the_run_dir(tmp_path, capsys):
    """--out is a file name in the run dir: a path is refused before any evaluation."""
    for out in ("../x.json", "sub/x.json", ".."):
        rc = cli.main(["eval", "--run-dir", str(tmp_path / "r"), "--out", out])
        assert rc == 2 and f"--out {out!r} must be a file name" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists() and not (tmp_path / "r").exists()


def test_cli_plot_names_a_missing_column_and_writes_nothing(tmp_path, capsys):
    """An episodes.csv without the x column asked for (an old or foreign log) is a named error
    listing the columns it has, before any image is written; another x plots it."""
    run = tmp_path / "r"
    run.mkdir()
    (run / "episodes.csv").write_text("episode,steps,return\n1,100,5.0\n2,200,7.0\n")
    out = tmp_path / "curves.png"
    rc = cli.main(["plot", "--run-dir", str(run), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "no 'frames' column (it has episode, steps, return)" in err
    assert not out.exists()
    assert cli.main(["plot", "--run-dir", str(run), "--out", str(out), "--x", "steps"]) == 0
    assert out.stat().st_size > 0


def test_cli_rejects_unknown_method_and_field(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["train", "--method", "rainbow", "--steps", "10", "--run-dir", str(tmp_path)])
    assert e.value.code == 2
    assert "rainbow" in capsys.readouterr().err
    rc = cli.main(["train", "--steps", "10", "--set", "gama=0.9", "--run-dir", str(tmp_path)])
    assert rc == 2 and "gama" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="key=value"):
        cli.main(["train", "--steps", "10", "--set", "lr", "--run-dir", str(tmp_path)])


def test_save_json_keeps_the_data_and_puts_each_list_on_one_line(tmp_path):
    """An evaluation-shaped dict (nested records, per-episode lists, a NaN, a non-str key)
    reads back equal, each number list on one line, in less than indent=2 takes."""
    import json
    import math

    ev = {"env": {"name": "robotnav"}, "n": 3, "best": {"held_out": {
        "seeds": [1000000000, 1000000001, 1000000002], "returns": [1.25, -3.5, 0.0],
        "poses": [[[0.1, 0.2], [0.3, 0.4]], [[1.0, 2.0]]], "mean_loss": math.nan,
        "episodes": [{"i": 0, "ok": True}, {"i": 1, "ok": None}]}}, 7: "seven"}  # fmt: skip
    save_json(tmp_path / "eval.json", ev)
    text = (tmp_path / "eval.json").read_text()
    back = load_json(tmp_path / "eval.json")
    held = back["best"]["held_out"]
    assert held["seeds"] == [1000000000, 1000000001, 1000000002]
    assert held["returns"] == [1.25, -3.5, 0.0] and math.isnan(held["mean_loss"])
    assert held["poses"] == [[[0.1, 0.2], [0.3, 0.4]], [[1.0, 2.0]]]
    assert held["episodes"] == [{"i": 0, "ok": True}, {"i": 1, "ok": None}]
    assert back["7"] == "seven" and back["env"] == {"name": "robotnav"}
    assert text.splitlines()[7] == '      "seeds": [1000000000, 1000000001, 1000000002],'
    assert '"poses": [[[0.1, 0.2], [0.3, 0.4]], [[1.0, 2.0]]],' in text
    assert text.endswith("}\n") and len(text) < len(json.dumps(ev, indent=2))


@pytest.mark.parametrize("per_kind", [5, 50])
def test_cli_eval_of_carracing_writes_the_file_the_campaign_reads(tmp_path, monkeypatch, per_kind):
    """`eval --episodes N` on a CarRacing run evaluates N tracks per colour kind, 2N in all,
    and saves them where the campaign looks for N per kind (eval.json for 5, eval_100.json
    for 50), so a run evaluated from the CLI reaches the report."""
    from dqnlib import campaign, carracing, envs
    from dqnlib import runs as runs_pkg

    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "config.json").write_text(
        json.dumps({"dqn": {}, "env": {"name": "carracing", "frame_stack": 4}})
    )
    asked = {}

    def fake_eval(policy, cfg, n_per_kind, progress):
        asked["n_per_kind"] = n_per_kind
        return {"mean": 1.0, "std": 0.0, "returns": [1.0] * (2 * n_per_kind)}

    monkeypatch.setattr(envs, "env_spaces", lambda cfg: ((4, 96, 96), 5))
    monkeypatch.setattr(runs_pkg, "load_policy", lambda *a, **k: object())
    monkeypatch.setattr(carracing, "evaluate_carracing", fake_eval)
    args = ["eval", "--run-dir", str(run_dir), "--no-progress", "--episodes", str(per_kind)]
    assert cli.main(args) == 0
    assert asked["n_per_kind"] == per_kind
    written = [p.name for p in run_dir.glob("eval*.json")]
    assert written == [campaign.eval_file(per_kind)]
