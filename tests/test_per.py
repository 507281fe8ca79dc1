"""Prioritized replay (an extra beyond the brief): the sum tree, the proportional draw, the
importance-sampling weights, the priorities' life cycle, the weighted update and an exact
resume. Expected values are worked out by hand in the comments."""

from __future__ import annotations

import csv

import gymnasium as gym
import numpy as np
import pytest
import torch
import torch.nn.functional as F
from tiny_envs import pixels_env

from dqnlib.agent import DQNAgent
from dqnlib.config import DQNConfig, preset
from dqnlib.replay import (
    Batch,
    FrameReplayBuffer,
    PrioritizedReplay,
    Replay,
    ReplayBuffer,
    SumTree,
)
from dqnlib.train import make_replay, train

# --- the sum tree ------------------------------------------------------------------------------


def test_the_sum_tree_sums_and_finds_by_running_sum():
    t = SumTree(5)  # 5 leaves in an 8-leaf tree; leaves 5..7 stay 0
    t.set([0, 1, 2, 3, 4], [1.0, 2.0, 0.0, 3.0, 4.0])
    assert t.total == 10.0
    # running sums: leaf 0 spans [0, 1), 1 [1, 3), 2 nothing, 3 [3, 6), 4 [6, 10)
    got = t.find(np.array([0.0, 0.99, 1.0, 2.99, 3.0, 5.99, 6.0, 9.99]))
    assert got.tolist() == [0, 0, 1, 1, 3, 3, 4, 4]
    t.set([4, 4], [0.5, 1.5])  # a repeated leaf takes its last value
    assert t.total == 7.5 and t.values([3, 4]).tolist() == [3.0, 1.5]
    # every internal node is its children's sum after the changes
    n = t.leaves_at
    assert all(t.tree[i] == t.tree[2 * i] + t.tree[2 * i + 1] for i in range(1, n))


def test_the_sum_tree_never_picks_a_zero_leaf_and_checks_its_input():
    t = SumTree(4)
    t.set([0, 1, 2, 3], [1.0, 0.0, 0.0, 0.0])
    assert t.find(np.array([0.0, 0.5, 1.0, 7.0])).tolist() == [0, 0, 0, 0]  # past the end too
    one = SumTree(1)
    one.set([0], 2.0)
    assert one.total == 2.0 and one.find(np.array([1.9])).tolist() == [0]
    with pytest.raises(ValueError, match="finite and >= 0"):
        t.set([0], -1.0)
    with pytest.raises(IndexError, match=r"out of range \[0, 4\)"):
        t.set([4], 1.0)


# --- the buffer --------------------------------------------------------------------------------


def filled(alpha=1.0, n=4, beta=0.4, beta_steps=0, seed=0):
    buf = PrioritizedReplay(ReplayBuffer(n, (1,), seed=seed), alpha, beta, beta_steps)
    for t in range(n):
        buf.add([float(t)], t % 2, float(t), [float(t)], False, False)
    return buf


def test_draws_follow_the_priorities_to_the_power_alpha():
    # |delta| = 1, 2, 3, 4 (eps 1e-6 aside), alpha = 0.5: p = 1, 1.414, 1.732, 2 (sum 6.146),
    # so P = 0.163, 0.230, 0.282, 0.325
    buf = filled(alpha=0.5)
    buf.update_priorities(np.arange(4), np.array([1.0, -2.0, 3.0, 4.0]))  # sign does not matter
    p = np.sqrt(np.array([1.0, 2.0, 3.0, 4.0]))
    want = p / p.sum()
    counts = np.zeros(4)
    for _ in range(8_000):
        counts += np.bincount(buf.sample(4).indices, minlength=4)
    assert counts / counts.sum() == pytest.approx(want, abs=0.01)


def test_the_weights_undo_the_draw_at_beta_and_are_scaled_by_the_batch_maximum():
    # alpha = 1, |delta| = 1, 3 (eps aside) on 2 of 4 slots, slots 2 and 3 keep priority 1:
    # P = 1/6, 3/6, 1/6, 1/6; N = 4, beta = 0.5: w = (4 P)^-0.5 = 1.2247, 0.7071, 1.2247, 1.2247
    buf = filled(alpha=1.0, beta=0.5)
    buf.update_priorities(np.array([0, 1]), np.array([1.0, 3.0]))
    b = buf.sample(4)
    full = {0: 1.2247449, 1: 0.7071068, 2: 1.2247449, 3: 1.2247449}
    raw = np.array([full[int(i)] for i in b.indices])
    assert b.weights.numpy() == pytest.approx(raw / raw.max(), rel=1e-5)
    # the batch is the buffer's batch at the drawn slots
    assert b.obs.flatten().tolist() == [float(i) for i in b.indices]
    assert b.rewards.tolist() == [float(i) for i in b.indices]


def test_beta_rises_linearly_to_one():
    buf = filled(beta=0.4, beta_steps=1_000)
    got = []
    for step in (0, 250, 1_000, 5_000):
        buf.set_step(step)
        got.append(buf.beta)
    assert got == pytest.approx([0.4, 0.55, 1.0, 1.0])
    fixed = filled(beta=0.7, beta_steps=0)
    fixed.set_step(10_000)
    assert fixed.beta == 0.7


def test_new_transitions_get_the_largest_priority_so_far():
    buf = filled(alpha=0.5, n=3)
    assert buf.tree.values().tolist() == [1.0, 1.0, 1.0]  # 1 before any TD error
    buf.update_priorities(np.array([0, 1]), np.array([8.0, 0.0]))  # (8 + 1e-6)^0.5
    assert buf.max_priority == pytest.approx(np.sqrt(8.0))
    buf.add([9.0], 0, 0.0, [9.0], False, False)  # the ring overwrites slot 0
    assert buf.tree.values(0) == pytest.approx(np.sqrt(8.0))
    assert buf.tree.values(1) == pytest.approx(1e-3)  # (0 + 1e-6)^0.5


def test_transitions_a_frame_buffer_drops_get_priority_zero():
    # episodes of 1 step cost 2 frames each: the frame ring (capacity 40 + stack 1 + 1 + 2 =
    # 44 frames) holds 22 such transitions, fewer than the 40 slots, so it evicts early
    inner = FrameReplayBuffer(40, (1,), stack=1, seed=0)
    buf = PrioritizedReplay(inner, alpha=1.0)
    for t in range(60):
        buf.add(np.array([[t % 256]], np.uint8), 0, 0.0, np.array([[(t + 1) % 256]], np.uint8),
                True, False)  # fmt: skip
    valid = set(inner.valid_indices().tolist())
    assert len(valid) == len(inner) < 40
    pr = buf.tree.values()
    assert {i for i in range(40) if pr[i] > 0} == valid
    assert buf.tree.total == pytest.approx(len(valid))
    for _ in range(50):
        assert set(buf.sample(8).indices.tolist()) <= valid


def test_a_prioritized_replay_implements_the_replay_protocol():
    buf = filled(n=4)
    assert isinstance(buf, Replay)
    assert (buf.capacity, buf.pos, buf.full, len(buf)) == (4, 0, True, 4)
    frames = PrioritizedReplay(FrameReplayBuffer(8, (1,), stack=1), alpha=1.0)
    assert isinstance(frames, Replay) and (frames.capacity, frames.pos) == (8, 0)


def test_after_update_gives_the_batch_its_td_errors_as_priorities():
    buf, twin = filled(alpha=0.5), filled(alpha=0.5)
    batch = buf.sample(4)
    assert batch.indices.tolist() == twin.sample(4).indices.tolist()
    td = torch.tensor([1.0, -2.0, 3.0, 4.0])
    buf.after_update(batch, td)  # the agent's td_errors tensor
    twin.update_priorities(batch.indices, td.numpy())
    assert np.array_equal(buf.tree.tree, twin.tree.tree)
    assert buf.max_priority == twin.max_priority == pytest.approx(2.0)


def test_a_full_vector_ring_moves_only_the_overwritten_slots_priority():
    buf = filled(alpha=1.0, n=4)
    buf.update_priorities(np.arange(4), np.array([1.0, 2.0, 3.0, 4.0]))
    before = buf.tree.values().copy()
    buf.add([9.0], 0, 0.0, [9.0], False, False)  # overwrites slot 0 with the largest, 4
    assert buf.tree.values().tolist() == [pytest.approx(4.0), *before[1:].tolist()]


def test_a_state_round_trip_draws_the_same_and_a_uniform_state_is_refused():
    a = filled(alpha=0.6, n=8)
    a.update_priorities(np.arange(4), np.array([0.1, 2.0, 0.5, 7.0]))
    b = PrioritizedReplay(ReplayBuffer(8, (1,)), alpha=0.6)
    b.load_state_dict(a.state_dict())
    assert b.max_priority == a.max_priority and len(b) == len(a) == 8
    assert a.sample(5).indices.tolist() == b.sample(5).indices.tolist()
    with pytest.raises(ValueError, match="'per_priorities'"):
        b.load_state_dict(ReplayBuffer(8, (1,)).state_dict())
    with pytest.raises(ValueError, match=r"'per_priorities' has shape \(8,\), expected \(4,\)"):
        PrioritizedReplay(ReplayBuffer(4, (1,)), alpha=0.6).load_state_dict(a.state_dict())


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"alpha": 1.5}, r"alpha must be in \[0, 1\], got 1.5"),
        ({"beta": -0.1}, r"beta must be in \[0, 1\], got -0.1"),
        ({"beta_steps": 2.5}, r"beta_steps must be an integer >= 0, got 2.5"),
        ({"eps": 0.0}, r"eps must be > 0, got 0.0"),
    ],
)
def test_bad_buffer_settings_name_the_value(kwargs, message):
    with pytest.raises(ValueError, match=message):
        PrioritizedReplay(ReplayBuffer(4, (1,)), **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"per_alpha": 1.5}, r"per_alpha=1.5 is out of range: must be in \[0, 1\]"),
        ({"per_beta": "high"}, r"per_beta='high' is not allowed"),
        ({"per_beta_steps": -1}, r"per_beta_steps=-1 is out of range"),
    ],
)
def test_bad_config_settings_name_the_value(kwargs, message):
    with pytest.raises(ValueError, match=message):
        DQNConfig(**kwargs)


def test_make_replay_wraps_only_when_alpha_is_set():
    env = gym.make("CartPole-v1")
    assert type(make_replay(env, DQNConfig(), torch.device("cpu"))) is ReplayBuffer
    per = make_replay(env, DQNConfig(per_alpha=0.6, per_beta=0.5, per_beta_steps=10),
                      torch.device("cpu"))  # fmt: skip
    assert isinstance(per, PrioritizedReplay) and isinstance(per.buffer, ReplayBuffer)
    assert (per.alpha, per.beta0, per.beta_steps) == (0.6, 0.5, 10)


# --- the update --------------------------------------------------------------------------------


@pytest.mark.parametrize("loss", ["huber", "mse"])
def test_the_update_weights_each_samples_loss_and_keeps_its_td_error(loss):
    cfg = DQNConfig(hidden=(4,), batch_size=3, learning_starts=3, buffer_size=3, loss=loss,
                    gamma=0.9, grad_clip=None)  # fmt: skip
    agent = DQNAgent((2,), 2, cfg, device="cpu")
    obs = torch.tensor([[0.5, -1.0], [2.0, 0.0], [-0.3, 0.7]])
    nxt = torch.tensor([[1.0, 1.0], [0.0, -2.0], [0.2, 0.2]])
    acts = torch.tensor([0, 1, 1])
    rew = torch.tensor([1.0, -0.5, 2.0])
    term = torch.tensor([0.0, 1.0, 0.0])
    w = torch.tensor([1.0, 0.25, 0.5])
    with torch.no_grad():  # eq. 4 by hand, from the nets before the step
        q = agent.online(obs).gather(1, acts.view(-1, 1)).squeeze(1)
        y = rew + 0.9 * (1 - term) * agent.target(nxt).max(1).values
    d = (q - y).abs()
    each = torch.where(d < 1, 0.5 * d**2, d - 0.5) if loss == "huber" else d**2
    batch = Batch(obs, acts, rew, nxt, term, weights=w, indices=np.arange(3))
    got = agent.update(batch)
    assert got == pytest.approx(float((w * each).mean()), rel=1e-6)
    assert agent.td_errors.numpy() == pytest.approx(d.numpy(), rel=1e-6)
    # weights of 1 give the unweighted loss
    twin = DQNAgent((2,), 2, cfg, device="cpu")
    plain = twin.update(Batch(obs, acts, rew, nxt, term))
    again = DQNAgent((2,), 2, cfg, device="cpu")
    ones = again.update(Batch(obs, acts, rew, nxt, term, weights=torch.ones(3)))
    assert ones == pytest.approx(plain, rel=1e-6)
    ref = F.smooth_l1_loss(q, y) if loss == "huber" else F.mse_loss(q, y)
    assert plain == pytest.approx(float(ref), rel=1e-6)


# --- training ----------------------------------------------------------------------------------


def small(**overrides):
    base = dict(hidden=(16,), buffer_size=2_000, learning_starts=64, batch_size=32,
                train_every=4, target_update=100, eps_decay_steps=500, lr=1e-3, seed=3,
                per_alpha=0.6, per_beta=0.4, per_beta_steps=600)  # fmt: skip
    return preset("dqn", **{**base, **overrides})


class CtrlCAt(gym.Wrapper):
    """Ctrl-C at the ``at``-th env step."""

    def __init__(self, env, at):
        super().__init__(env)
        self.n, self.at = 0, at

    def step(self, action):
        self.n += 1
        if self.n == self.at:
            raise KeyboardInterrupt
        return self.env.step(action)


def rows(run_dir):
    with open(run_dir / "episodes.csv") as f:
        return [(r["steps"], r["return"], r["mean_loss"]) for r in csv.DictReader(f)]


def test_a_prioritized_run_interrupted_resumes_exactly(tmp_path):
    kw = dict(env_config={"name": "CartPole-v1"}, progress=False, log=lambda *_: None,
              checkpoint_every=100, save_replay=True)  # fmt: skip
    ref = train(gym.make("CartPole-v1"), small(), 600, tmp_path / "ref", **kw)
    assert ref.stop_reason == "budget" and isinstance(ref.agent, DQNAgent)
    cut = tmp_path / "cut"
    first = train(CtrlCAt(gym.make("CartPole-v1"), 350), small(), 600, cut, **kw)
    assert first.stop_reason == "interrupted" and first.steps < 600
    second = train(gym.make("CartPole-v1"), small(), 600, cut, resume=True, **kw)
    assert second.steps == 600
    # the same episodes and the same losses: the priorities came back with the replay
    assert rows(cut) == rows(tmp_path / "ref")
    for a, b in zip(second.agent.online.parameters(), ref.agent.online.parameters(),
                    strict=True):  # fmt: skip
        assert torch.equal(a, b)


def test_a_prioritized_frame_replay_is_saved_and_restored_with_the_checkpoint(tmp_path):
    # frame stacks: PrioritizedReplay around a FrameReplayBuffer, through the replay files
    # (chunks); 28 steps = 4 whole episodes of 7, so the replay is saved; a buffer of 20 keeps
    # the last 20 transitions, and the priorities of the overwritten slots were replaced
    from dqnlib.runs import safe_load

    cfg = small(conv=((4, 3, 1),), hidden=(8,), learning_starts=16, batch_size=8,
                buffer_size=20, seed=1)  # fmt: skip
    kw = dict(env_config={"name": "CartPole-v1"}, progress=False, save_replay=True)
    first = train(pixels_env(), cfg, 28, tmp_path, log=lambda *_: None,
                  **kw)  # fmt: skip
    saved = first.agent is not None and safe_load(tmp_path / "checkpoint.pt")["replay_saved"]
    assert saved is True
    logs: list[str] = []
    res = train(pixels_env(), cfg, 42, tmp_path, resume=True,
                log=logs.append, **kw)  # fmt: skip
    assert res.steps == 42 and any("replay restored (20)" in m for m in logs)
    ref = tmp_path / "ref"
    train(pixels_env(), cfg, 42, ref, log=lambda *_: None, **kw)
    assert rows(tmp_path) == rows(ref)  # as if never stopped: the same losses
