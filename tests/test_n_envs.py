"""Several envs stepped side by side (``train`` given a list of envs): the per-env replay, the
seeds, the replay ratio, the checkpoint barrier and exact resume, the CLI and the spec key.

Runs are tiny CartPole / pixel budgets (a few hundred agent steps) with small nets.
"""

from __future__ import annotations

import csv
import json
import textwrap

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.wrappers import FrameStackObservation

from dqnlib import __main__ as cli
from dqnlib.agent import DQNAgent
from dqnlib.campaign import parse_spec
from dqnlib.config import DQNConfig, preset
from dqnlib.replay import FrameReplayBuffer, PerEnvReplay, ReplayBuffer
from dqnlib.runs import EPISODE_FIELDS, EnvSlots, episode_seed, load_json, safe_load
from dqnlib.train import make_replay, train

ENV = {"name": "CartPole-v1"}


def small(**overrides):
    base = dict(hidden=(16,), buffer_size=2_000, learning_starts=64, batch_size=32,
                train_every=4, target_update=100, eps_decay_steps=500, eps_end=0.05, lr=1e-3,
                seed=3)  # fmt: skip
    return preset("dqn", **{**base, **overrides})


class VaryingPixels(gym.Env):
    """6x6 uint8 frames; episodes of 4 to 9 steps (drawn at reset), so envs end apart."""

    observation_space = gym.spaces.Box(0, 255, (6, 6), np.uint8)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.length = 0, int(self.np_random.integers(4, 10))
        return self._frame(), {}

    def _frame(self):
        return np.full((6, 6), 10 * self.t + int(self.np_random.integers(5)), np.uint8)

    def step(self, action):
        self.t += 1
        return self._frame(), float(action) - 0.5, self.t >= self.length, False, {}


def pixels(n=1):
    return [FrameStackObservation(VaryingPixels(), 3) for _ in range(n)]


PIXEL_CFG = dict(conv=((4, 3, 1),), hidden=(8,), learning_starts=16, batch_size=8, seed=1,
                 buffer_size=300)  # fmt: skip


class SeedLog(gym.Wrapper):
    """Records the seed of every reset."""

    def __init__(self, env, seeds: list):
        super().__init__(env)
        self.seeds = seeds

    def reset(self, **kwargs):
        self.seeds.append(kwargs.get("seed"))
        return self.env.reset(**kwargs)


class InterruptAt(gym.Wrapper):
    """Raises KeyboardInterrupt on the env step after ``k`` successful ones (a Ctrl-C)."""

    def __init__(self, env, k):
        super().__init__(env)
        self.k, self.calls = k, 0

    def step(self, action):
        if self.calls == self.k:
            raise KeyboardInterrupt
        self.calls += 1
        return self.env.step(action)


def run(run_dir, steps, envs, cfg=None, **kw):
    kw.setdefault("overlap", False)  # in-process: fast, and a test's Ctrl-C reaches the loop
    return train(envs, cfg if cfg is not None else small(), steps, run_dir, env_config=ENV,
                 progress=False, log=kw.pop("log", lambda *_: None), **kw)  # fmt: skip


def cartpoles(n, wrap=None):
    return [wrap(gym.make("CartPole-v1"), k) if wrap else gym.make("CartPole-v1")
            for k in range(n)]  # fmt: skip


def rows(run_dir):
    """episodes.csv's rows without the wall time (text, as written)."""
    with open(run_dir / "episodes.csv", newline="") as f:
        return [{k: v for k, v in r.items() if k != "wall_time"} for r in csv.DictReader(f)]


def weights(run_dir):
    agent = safe_load(run_dir / "checkpoint.pt")["agent"]
    return {f"{net}.{k}": v for net in ("online", "target") for k, v in agent[net].items()}


def same_weights(a, b):
    wa, wb = weights(a), weights(b)
    return wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)


# --- the per-env replay ------------------------------------------------------------------------


def _feed(buffers_of, n_envs=2, steps=60, seed=0):
    """Play ``n_envs`` pixel envs step by step, adding env k's transitions to buffers_of(k)."""
    envs = pixels(n_envs)
    rng = np.random.default_rng(seed)
    obs = [e.reset(seed=k)[0] for k, e in enumerate(envs)]
    for _ in range(steps):
        for k, e in enumerate(envs):
            a = int(rng.integers(2))
            nxt, r, term, trunc, _ = e.step(a)
            for b in buffers_of(k):
                b.add(obs[k], a, r, nxt, term, trunc)
            obs[k] = e.reset()[0] if term or trunc else nxt


@pytest.mark.parametrize("n_step", [1, 3])
def test_per_env_replay_equals_separate_single_env_buffers(n_step):
    def frames():
        return FrameReplayBuffer(50, (6, 6), 3, seed=0, n_step=n_step, gamma=0.9)

    per_env = PerEnvReplay([frames(), frames()], seed=5)
    alone = [frames(), frames()]
    _feed(lambda k: (per_env.envs[k], alone[k]))  # 60 steps each: both rings wrapped
    assert len(per_env) == sum(len(b) for b in alone) > 80
    for mine, theirs in zip(per_env.envs, alone, strict=True):
        a, b = mine.batch_at(mine.valid_indices()), theirs.batch_at(theirs.valid_indices())
        for field in ("obs", "next_obs", "actions", "rewards", "terminated", "discount"):
            x, y = getattr(a, field), getattr(b, field)
            assert (x is None and y is None) or torch.equal(x, y), field
    # A sample draws from the union: every (obs, action, next_obs) is one of some env's.
    every = set()
    for b in alone:
        full = b.batch_at(b.valid_indices())
        trios = zip(full.obs, full.actions, full.next_obs, strict=True)
        every |= {(o.numpy().tobytes(), int(a), n.numpy().tobytes()) for o, a, n in trios}
    got = set()
    for _ in range(4):
        batch = per_env.sample(80)
        trios = zip(batch.obs, batch.actions, batch.next_obs, strict=True)
        got |= {(o.numpy().tobytes(), int(a), n.numpy().tobytes()) for o, a, n in trios}
    assert got <= every and len(got) > 50  # both envs' transitions, never a mixed stack
    assert (batch.discount is None) == (n_step == 1)


def test_one_shared_frame_buffer_would_refuse_two_envs():
    """Why a buffer per env: two envs' steps interleaved in one frame ring break its chaining."""
    shared = FrameReplayBuffer(50, (6, 6), 3, seed=0)
    with pytest.raises(ValueError, match="chained"):
        _feed(lambda k: (shared,), steps=3)


def test_per_env_replay_state_round_trip_and_refusals():
    def vector():
        return ReplayBuffer(20, (2,), seed=0)

    a = PerEnvReplay([vector(), vector()], seed=1)
    for t in range(30):
        a.envs[t % 2].add([t, t], t % 2, 1.0, [t + 1, t + 1], t % 5 == 4, False)
    b = PerEnvReplay([vector(), vector()], seed=9)
    b.load_state_dict(a.state_dict())
    x, y = a.sample(16), b.sample(16)
    assert torch.equal(x.obs, y.obs) and torch.equal(x.actions, y.actions)
    with pytest.raises(ValueError, match="n_envs=2, not 3"):
        PerEnvReplay([vector(), vector(), vector()]).load_state_dict(a.state_dict())
    with pytest.raises(TypeError, match=r"replay.envs\[k\]"):
        a.add([0, 0], 0, 0.0, [0, 0], False, False)
    env = gym.make("CartPole-v1")
    made = make_replay(env, small(buffer_size=101), torch.device("cpu"), n_envs=2)
    assert isinstance(made, PerEnvReplay) and [b.capacity for b in made.envs] == [51, 51]
    with pytest.raises(ValueError, match="prioritized"):
        make_replay(env, small(per_alpha=0.6), torch.device("cpu"), n_envs=2)


def test_act_batch_is_act_for_each_env():
    agent = DQNAgent((4,), 3, DQNConfig(hidden=(8,), seed=0), device="cpu")
    obs = [np.random.default_rng(i).normal(size=4).astype(np.float32) for i in range(5)]
    greedy = agent.act_batch(obs, 0.0)
    assert greedy == [agent.act(o, 0.0) for o in obs]
    state = agent.rng.bit_generator.state
    mixed = agent.act_batch(obs, 0.5)
    agent.rng.bit_generator.state = state
    assert mixed == [agent.act(o, 0.5) for o in obs]  # the same coins, in env order


# --- training with several envs ----------------------------------------------------------------


def test_two_envs_same_seed_same_episodes_and_own_seed_streams(tmp_path):
    seeds: list[list] = [[], []]
    res = run(tmp_path / "a", 600, cartpoles(2, lambda e, k: SeedLog(e, seeds[k])))
    run(tmp_path / "b", 600, cartpoles(2))
    got = rows(tmp_path / "a")
    assert got == rows(tmp_path / "b") and same_weights(tmp_path / "a", tmp_path / "b")
    assert len(got) > 10 and {r["env"] for r in got} == {"0", "1"}
    assert [int(r["episode"]) for r in got] == list(range(len(got)))  # in order of finishing
    for k in (0, 1):  # env k's j-th episode: seed episode_seed(3, 2 j + k)
        assert seeds[k] == [episode_seed(3, 2 * j + k) for j in range(len(seeds[k]))]
    assert len(seeds[0]) + len(seeds[1]) == len(got) + 2  # every episode, and two under way
    with open(tmp_path / "a" / "episodes.csv", newline="") as f:
        assert next(csv.reader(f)) == [*EPISODE_FIELDS, "env"]
    assert load_json(tmp_path / "a" / "config.json")["n_envs"] == 2
    assert res.steps == 600 and sum(int(r["length"]) for r in got) <= 600
    run(tmp_path / "c", 600, cartpoles(2), small(seed=4))
    assert rows(tmp_path / "c") != got  # the seed matters


def test_workers_give_the_in_process_results(tmp_path):
    run(tmp_path / "a", 300, cartpoles(2))
    run(tmp_path / "b", 300, cartpoles(2), overlap=None)  # the default: a worker per env
    assert rows(tmp_path / "a") == rows(tmp_path / "b")
    assert same_weights(tmp_path / "a", tmp_path / "b")


def test_one_env_logs_as_before(tmp_path):
    run(tmp_path, 200, gym.make("CartPole-v1"))
    with open(tmp_path / "episodes.csv", newline="") as f:
        assert next(csv.reader(f)) == list(EPISODE_FIELDS)
    assert "n_envs" not in load_json(tmp_path / "config.json")


@pytest.mark.parametrize("n_envs", [1, 2, 4])
def test_updates_per_env_step_do_not_depend_on_n_envs(tmp_path, n_envs):
    # train_every=4: an update each 4 agent steps of all envs together once 64 are stored:
    # steps 68, 72, ..., 400 with one env, every other vector step with two, ...
    envs = cartpoles(n_envs) if n_envs > 1 else gym.make("CartPole-v1")
    res = run(tmp_path, 400, envs, small(gradient_steps=2))
    assert res.agent.updates == 2 * len(range(68, 401, 4))


def test_env_slots_barrier():
    s = EnvSlots(3)
    s.waiting = [2]
    assert s.stepping(10) == [0, 1] and s.stepping(1) == [0]
    s.to_start = [2, 0]
    assert s.starts() == [2, 0] and s.starts() == []


@pytest.mark.parametrize("kind", ["cartpole", "pixels"])
def test_interrupted_and_resumed_two_env_run_equals_an_uninterrupted_one(tmp_path, kind):
    if kind == "cartpole":
        cfg, steps, every = small(), 900, 150
        make = cartpoles
    else:
        cfg, steps, every = small(**PIXEL_CFG), 300, 40
        make = pixels
    kw = dict(save_replay=True, checkpoint_every=every)
    run(tmp_path / "a", steps, make(2), cfg, **kw)
    logs: list[str] = []
    envs = make(2)
    envs[1] = InterruptAt(envs[1], int(steps * 0.4))
    res = run(tmp_path / "b", steps, envs, cfg, log=logs.append, **kw)
    assert res.stop_reason == "interrupted" and res.steps < steps
    assert any("resume redoes the" in m for m in logs)  # kept the last checkpoint and replay
    ck = safe_load(tmp_path / "b" / "checkpoint.pt")
    assert ck["replay_saved"] and sum(ck["env_episodes"]) == ck["episode"]
    logs.clear()
    run(tmp_path / "b", steps, make(2), cfg, resume=True, log=logs.append, **kw)
    assert any("replay restored" in m for m in logs)
    assert rows(tmp_path / "a") == rows(tmp_path / "b")
    assert same_weights(tmp_path / "a", tmp_path / "b")
    # Each checkpoint waited for every env's episode end: at the checkpoint's step, the
    # episodes it counts are exactly those ended by then.
    ended = [r for r in rows(tmp_path / "a") if int(r["steps"]) <= ck["step"]]
    assert len(ended) == ck["episode"]
    per_env = [sum(r["env"] == str(k) for r in ended) for k in (0, 1)]
    assert per_env == ck["env_episodes"]


def test_resume_refuses_another_n_envs(tmp_path):
    run(tmp_path, 200, cartpoles(2))
    with pytest.raises(ValueError, match="n_envs=2 envs, not 1"):
        run(tmp_path, 300, gym.make("CartPole-v1"), resume=True)
    run(tmp_path, 300, cartpoles(2), resume=True)  # the same n_envs goes on


def test_envs_must_be_alike():
    with pytest.raises(ValueError, match="share their observation and action spaces"):
        train([gym.make("CartPole-v1"), gym.make("Acrobot-v1")], small(), 10, progress=False)
    env = gym.make("CartPole-v1")
    with pytest.raises(ValueError, match="distinct objects"):
        train([env, env], small(), 10, progress=False)


# --- command line and campaign spec ------------------------------------------------------------


def test_cli_n_envs_and_its_resume(tmp_path, capsys):
    d = tmp_path / "run"
    args = ["train", "--run-dir", str(d), "--env", "CartPole-v1", "--method", "dqn",
            "--steps", "150", "--no-progress", "--n-envs", "2",
            "--set", "hidden=[8]", "--set", "learning_starts=32"]  # fmt: skip
    assert cli.main(args) == 0
    assert load_json(d / "config.json")["n_envs"] == 2
    resume = ["train", "--run-dir", str(d), "--steps", "250", "--no-progress", "--resume"]
    assert cli.main(resume) == 0  # the run's own n_envs
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["steps"] == 250
    assert cli.main([*resume[:4], "300", "--no-progress", "--resume", "--n-envs", "3"]) == 2
    assert "n_envs=2 envs, not 3" in capsys.readouterr().err


def test_spec_n_envs(tmp_path):
    spec = tmp_path / "s.toml"
    body = """
        name = "t"
        env = "CartPole-v1"
        steps = 100
        methods = ["dqn"]
        seeds = [0]
    """
    spec.write_text(textwrap.dedent(body))
    assert parse_spec(spec, tmp_path).n_envs == 1
    spec.write_text(textwrap.dedent(body) + "n_envs = 2\n")
    assert parse_spec(spec, tmp_path).n_envs == 2
    spec.write_text(textwrap.dedent(body) + "n_envs = 0\n")
    with pytest.raises(ValueError, match="n_envs=0 must be an integer >= 1"):
        parse_spec(spec, tmp_path)
