"""The env worker (dqnlib.worker) and the overlapped training loop."""

from __future__ import annotations

import csv
import os
import signal

import gymnasium as gym
import numpy as np
import pytest

from dqnlib.config import DQNConfig
from dqnlib.runs import safe_load
from dqnlib.train import train
from dqnlib.worker import EnvWorker, EnvWorkerError, InProcessEnv, fork_available

pytestmark = pytest.mark.skipif(not fork_available(), reason="the worker needs fork")


def small(**kw) -> DQNConfig:
    base = dict(hidden=(16,), batch_size=16, buffer_size=2_000, learning_starts=64)
    base.update(eps_decay_steps=300, target_update=50, seed=3)
    return DQNConfig(**{**base, **kw})


def quiet(_msg: str) -> None:
    pass


def rows(run_dir) -> list[dict[str, str]]:
    with open(run_dir / "episodes.csv") as f:
        out = list(csv.DictReader(f))
    for r in out:
        r.pop("wall_time")
    return out


class Boom(gym.Wrapper):
    """Raises on the ``at``-th step (counted across episodes)."""

    def __init__(self, env, at: int):
        super().__init__(env)
        self.at, self.n = at, 0

    def step(self, action):
        self.n += 1
        if self.n == self.at:
            raise RuntimeError(f"boom at step {self.n}")
        return self.env.step(action)


def test_worker_matches_in_process_step_for_step():
    a = InProcessEnv(gym.make("CartPole-v1"))
    b = EnvWorker(gym.make("CartPole-v1"))
    try:
        oa, _ = a.reset(seed=5)
        ob, _ = b.reset(seed=5)
        assert np.array_equal(oa, ob)
        for t in range(200):
            act = t % 2
            a.step_async(act)
            b.step_async(act)
            ra, rb = a.step_wait(), b.step_wait()
            assert np.array_equal(ra[0], rb[0]) and ra[1:4] == rb[1:4]
            if ra[2] or ra[3]:
                assert np.array_equal(a.reset(seed=t)[0], b.reset(seed=t)[0])
    finally:
        b.close()


def test_worker_protocol_errors_are_named():
    w = EnvWorker(gym.make("CartPole-v1"))
    try:
        w.reset(seed=0)
        with pytest.raises(EnvWorkerError, match="step_wait\\(\\) while the worker is idle"):
            w.step_wait()
        w.step_async(0)
        with pytest.raises(EnvWorkerError, match="step_async\\(\\) while the worker is stepping"):
            w.step_async(0)
        w.step_wait()
    finally:
        w.close()
    w.close()  # idempotent
    with pytest.raises(EnvWorkerError, match="closed"):
        w.reset(seed=0)


def test_env_error_comes_back_with_its_traceback():
    w = EnvWorker(Boom(gym.make("CartPole-v1"), at=3))
    try:
        w.reset(seed=0)
        w.step(0)
        w.step(0)
        with pytest.raises(EnvWorkerError, match="(?s)env raised.*RuntimeError: boom at step 3"):
            w.step(0)
    finally:
        w.close()


def test_dead_worker_is_an_error_not_a_hang():
    w = EnvWorker(gym.make("CartPole-v1"), timeout=20)
    try:
        w.reset(seed=0)
        os.kill(w._proc.pid, signal.SIGKILL)
        w._proc.join(5)
        with pytest.raises(EnvWorkerError, match="worker (died|is gone)"):
            w.step(0)
    finally:
        w.close()


def test_overlap_on_and_off_give_the_same_run(tmp_path):
    """Same seed, same episodes.csv (but wall time), same weights, with and without the worker."""
    res = {}
    for overlap in (False, True):
        d = tmp_path / str(overlap)
        res[overlap] = train(
            gym.make("CartPole-v1"), small(), 600, d, progress=False, overlap=overlap, log=quiet
        )
    assert rows(tmp_path / "False") == rows(tmp_path / "True")
    assert len(res[True].episodes) > 5
    a = safe_load(tmp_path / "False" / "checkpoint.pt")["agent"]["online"]
    b = safe_load(tmp_path / "True" / "checkpoint.pt")["agent"]["online"]
    assert all(np.array_equal(a[k].numpy(), b[k].numpy()) for k in a)


def test_overlap_on_carracing_gives_the_same_log(tmp_path):
    """The image path (uint8 frame stacks, CarRacing in the worker) equals in-process."""
    from dqnlib.carracing import make_carracing

    env_cfg = {"max_episode_steps": 60, "frame_stack": 2, "resize": 32}
    cfg = small(conv=((4, 8, 4),), hidden=(16,), learning_starts=20, batch_size=8)
    for overlap in (False, True):
        train(make_carracing(**env_cfg), cfg, 45, tmp_path / str(overlap), progress=False,
              overlap=overlap, log=quiet)  # fmt: skip
    assert rows(tmp_path / "False") == rows(tmp_path / "True")
    assert len(rows(tmp_path / "True")) == 3  # 45 decisions, 15 (60 frames) per episode


def test_env_crash_in_worker_keeps_a_resumable_run(tmp_path):
    cfg = small()
    with pytest.raises(EnvWorkerError, match="boom"):
        train(Boom(gym.make("CartPole-v1"), at=500), cfg, 2_000, tmp_path, progress=False,
              overlap=True, checkpoint_every=100, log=quiet)  # fmt: skip
    ck = safe_load(tmp_path / "checkpoint.pt")
    assert 100 <= ck["step"] < 500
    res = train(gym.make("CartPole-v1"), cfg, 800, tmp_path, resume=True, progress=False,
                overlap=True, log=quiet)  # fmt: skip
    assert res.stop_reason == "budget" and res.steps == 800


class Slow(gym.Wrapper):
    def step(self, action):
        import time

        time.sleep(1.5)
        return self.env.step(action)


def test_a_paused_process_is_not_a_timeout(monkeypatch):
    """The whole process stopped (SIGSTOP, a suspended laptop) while waiting: the wall time of
    the pause does not count towards the timeout, only the waiting does."""
    import dqnlib.worker as wk

    clock = iter(range(0, 10**9, 1000))  # each reading 1000 s after the last: a long pause
    monkeypatch.setattr(wk.time, "monotonic", lambda: float(next(clock)))
    w = EnvWorker(Slow(gym.make("CartPole-v1")), timeout=5)
    try:
        w.reset(seed=0)
        assert w.step(0)[1] == 1.0  # 1.5 s of real waiting < 5 s, despite the clock jumps
    finally:
        w.close()


def test_a_hung_worker_times_out():
    w = EnvWorker(Slow(gym.make("CartPole-v1")), timeout=0.5)
    try:
        w.reset(seed=0)
        with pytest.raises(EnvWorkerError, match="did not answer within"):
            w.step(0)
    finally:
        w.close()
