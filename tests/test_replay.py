"""Tests for dqnlib.replay: vector and frame-stacking replay buffers."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.wrappers import FrameStackObservation, TimeLimit

from dqnlib.replay import Batch, FrameReplayBuffer, Replay, ReplayBuffer

# ---------------------------------------------------------------------------
# 1. Vector buffer
# ---------------------------------------------------------------------------


def _vec_transition(t: int):
    obs = np.array([t, -t, 0.5 * t], dtype=np.float32)
    next_obs = np.array([t + 1, -(t + 1), 0.5 * (t + 1)], dtype=np.float32)
    return obs, t % 3, 10.0 * t, next_obs, t == 4, t == 6


def test_vector_buffer_before_wrap():
    buf = ReplayBuffer(capacity=5, obs_shape=(3,), seed=0)
    assert len(buf) == 0 and buf.pos == 0 and not buf.full
    for t in range(3):
        buf.add(*_vec_transition(t))
    assert len(buf) == 3 and buf.pos == 3 and not buf.full
    assert buf.actions[:3].tolist() == [0, 1, 2]


def test_vector_buffer_wraparound_and_sample():
    buf = ReplayBuffer(capacity=5, obs_shape=(3,), device=torch.device("cpu"), seed=0)
    for t in range(8):
        buf.add(*_vec_transition(t))
    assert len(buf) == 5
    assert buf.pos == 3  # 8 adds into 5 slots: next write goes to slot 8 % 5
    assert buf.full
    # Slot i holds the transition t in 3..7 with t % 5 == i.
    assert buf.obs[:, 0].tolist() == [5, 6, 7, 3, 4]
    assert buf.next_obs[:, 0].tolist() == [6, 7, 8, 4, 5]
    assert buf.actions.tolist() == [2, 0, 1, 0, 1]
    assert buf.rewards.tolist() == [50, 60, 70, 30, 40]
    assert buf.terminated.tolist() == [0, 0, 0, 0, 1]  # only t=4 terminated
    assert buf.truncated.tolist() == [False, True, False, False, False]  # only t=6
    assert buf.valid_indices().tolist() == [3, 4, 0, 1, 2]

    batches = [buf.sample(5) for _ in range(40)]  # batch_size may not exceed len == 5
    b = Batch(*(torch.cat(f) if f[0] is not None else None for f in zip(*batches, strict=True)))
    assert isinstance(batches[0], Batch)
    assert batches[0].obs.shape == (5, 3) and batches[0].next_obs.shape == (5, 3)
    assert b.actions.shape == b.rewards.shape == b.terminated.shape == (200,)
    assert b.obs.dtype == torch.float32 and b.next_obs.dtype == torch.float32
    assert b.actions.dtype == torch.int64
    assert b.rewards.dtype == torch.float32 and b.terminated.dtype == torch.float32
    assert all(x.device == torch.device("cpu") for x in batches[0] if x is not None)
    assert batches[0].discount is None  # one-step transitions: the agent's gamma

    seen = set()
    for k in range(200):
        t = int(b.obs[k, 0])
        assert 3 <= t <= 7
        seen.add(t)
        obs, a, r, nxt, term, _trunc = _vec_transition(t)
        assert b.obs[k].tolist() == obs.tolist()
        assert b.next_obs[k].tolist() == nxt.tolist()
        assert int(b.actions[k]) == a
        assert float(b.rewards[k]) == r
        # terminated and truncated are kept apart: t=6 was truncated, not terminated.
        assert float(b.terminated[k]) == (1.0 if t == 4 else 0.0)
    assert seen == {3, 4, 5, 6, 7}


def test_vector_buffer_keeps_uint8():
    buf = ReplayBuffer(4, (2, 2), obs_dtype=np.uint8, device="cpu")
    o = np.full((2, 2), 7, dtype=np.uint8)
    buf.add(o, 1, 0.0, o + 1, False, False)
    b = buf.sample(1)
    assert b.obs.dtype == torch.uint8 and b.obs.shape == (1, 2, 2)
    assert b.next_obs.tolist() == [[[8, 8], [8, 8]]]
    assert buf.nbytes == 2 * 4 * 4 * 1 + 4 * (8 + 4 + 4 + 1)


# ---------------------------------------------------------------------------
# 2./3. Frame buffer vs gymnasium FrameStackObservation
# ---------------------------------------------------------------------------

FRAME = (3, 4)


def _frame(episode: int, t: int) -> np.ndarray:
    """Frame t of an episode: pixel [0,0] = episode id, [0,1] = step, rest a pattern."""
    f = ((np.arange(12) * 13 + episode * 37 + t * 11) % 256).astype(np.uint8).reshape(FRAME)
    f[0, 0] = episode
    f[0, 1] = t
    return f


class _ImageEnv(gym.Env):
    """Emits distinct frames; episode e terminates after lengths[e] steps."""

    def __init__(self, lengths: list[int]):
        self.lengths = lengths
        self.observation_space = gym.spaces.Box(0, 255, FRAME, dtype=np.uint8)
        self.action_space = gym.spaces.Discrete(3)
        self.episode = -1
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.episode += 1
        self.t = 0
        return _frame(self.episode, 0), {}

    def step(self, action):
        self.t += 1
        terminated = self.t >= self.lengths[self.episode]
        reward = float(self.episode * 100 + self.t + action / 10)
        return _frame(self.episode, self.t), reward, terminated, False, {}


MAX_STEPS = 6  # TimeLimit: episodes longer than this end by truncation
# Natural lengths: > 6 get truncated at 6, exactly 6 ends terminated and truncated.
LENGTHS = [3, 9, 1, 5, 12, 2, 6, 4, 1, 1, 8, 7, 1, 2, 10, 3, 1, 1, 1, 5]


def _make_env(padding_type="reset"):
    env = TimeLimit(_ImageEnv(LENGTHS), max_episode_steps=MAX_STEPS)
    return FrameStackObservation(env, 4, padding_type=padding_type)


def _ids(stack: np.ndarray) -> list[tuple[int, int]]:
    return [(int(f[0, 0]), int(f[0, 1])) for f in stack]


def _expected_sampleable(ref, stored_frames, capacity, n_frames):
    """Brute force: among the last `capacity` transitions, those whose frames (by id)
    are all among the last `n_frames` frames stored."""
    kept = set(stored_frames[-n_frames:])
    return [
        k
        for k in range(max(0, len(ref) - capacity), len(ref))
        if set(_ids(ref[k]["obs"])) | set(_ids(ref[k]["next_obs"])) <= kept
    ]


def _check_against_reference(buf, ref, expected):
    valid = buf.valid_indices()
    assert len(buf) == len(expected) == len(valid)
    # Sampleable transitions are the most recent ones, in add order.
    assert valid.tolist() == [k % buf.capacity for k in expected]
    b = buf.batch_at(valid)
    for row, k in enumerate(expected):
        r = ref[k]
        assert np.array_equal(b.obs[row].numpy(), r["obs"])
        assert np.array_equal(b.next_obs[row].numpy(), r["next_obs"])
        assert int(b.actions[row]) == r["action"]
        assert float(b.rewards[row]) == np.float32(r["reward"])
        assert float(b.terminated[row]) == float(r["terminated"])
        # 3. no stack mixes two episodes (episode id is pixel [0, 0])
        eps = set(b.obs[row, :, 0, 0].tolist()) | set(b.next_obs[row, :, 0, 0].tolist())
        assert eps == {r["episode"]}


def _run_episodes(buf, check_every_add=True):
    env = _make_env()
    rng = np.random.default_rng(1)
    ref, stored_frames = [], []
    for e in range(len(LENGTHS)):
        obs, _ = env.reset()
        stored_frames.append((e, 0))
        assert obs.shape == (4, *FRAME)
        while True:
            a = int(rng.integers(3))
            next_obs, r, term, trunc, _ = env.step(a)
            buf.add(obs, a, r, next_obs, term, trunc)
            ref.append(
                dict(
                    obs=obs,
                    action=a,
                    reward=r,
                    next_obs=next_obs,
                    terminated=term,
                    truncated=trunc,
                    episode=e,
                )
            )
            stored_frames.append(_ids(next_obs)[-1])
            if check_every_add:
                expected = _expected_sampleable(ref, stored_frames, buf.capacity, buf.n_frames)
                _check_against_reference(buf, ref, expected)
            obs = next_obs
            if term or trunc:
                break
    return ref, stored_frames


def test_reference_env_behaves_as_assumed():
    env = _make_env()
    obs, _ = env.reset()
    assert _ids(obs) == [(0, 0)] * 4
    obs, *_ = env.step(0)
    assert _ids(obs) == [(0, 0), (0, 0), (0, 0), (0, 1)]
    # episode 1 (natural length 9) is truncated by TimeLimit at step 6
    for _ in range(2):
        obs, _, term, trunc, _ = env.step(0)
    assert term and not trunc
    env.reset()
    flags = [env.step(0)[2:4] for _ in range(MAX_STEPS)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])


@pytest.mark.parametrize("capacity", [20, 200])
def test_frame_buffer_matches_frame_stack_observation(capacity):
    buf = FrameReplayBuffer(capacity=capacity, frame_shape=FRAME, stack=4, seed=0)
    assert buf.n_frames == capacity + 4 + 1 + capacity // 20
    ref, stored_frames = _run_episodes(buf)
    n_total = sum(min(n, MAX_STEPS) for n in LENGTHS)
    assert len(ref) == n_total == 67
    assert any(r["truncated"] and not r["terminated"] for r in ref)
    assert any(r["truncated"] and r["terminated"] for r in ref)  # length-6 episode
    expected = _expected_sampleable(ref, stored_frames, capacity, buf.n_frames)
    if capacity == 200:
        assert expected == list(range(67))  # nothing overwritten
    else:
        assert buf.full and 0 < len(expected) <= 20
    _check_against_reference(buf, ref, expected)

    # Sampled transitions are reference ones (match on all fields).
    allowed = {k: ref[k] for k in expected}
    for _ in range(5):
        b = buf.sample(16)
        for row in range(16):
            matches = [
                k
                for k, r in allowed.items()
                if np.array_equal(b.obs[row].numpy(), r["obs"])
                and np.array_equal(b.next_obs[row].numpy(), r["next_obs"])
                and int(b.actions[row]) == r["action"]
                and float(b.rewards[row]) == np.float32(r["reward"])
                and float(b.terminated[row]) == float(r["terminated"])
            ]
            assert len(matches) == 1
        assert b.obs.dtype == torch.uint8 and b.obs.shape == (16, 4, *FRAME)
        assert b.actions.dtype == torch.int64 and b.terminated.dtype == torch.float32


def _stack_after(frames: list[np.ndarray], stack: int) -> np.ndarray:
    """Reset-padded stack ending at the last frame of `frames` (one episode)."""
    padded = [frames[0]] * (stack - 1) + frames
    return np.stack(padded[-stack:])


def test_short_episodes_make_old_transitions_unsampleable():
    # capacity 4, stack 2 -> n_frames = 4 + 2 + 1 + 0 = 7. Ten 1-step episodes write two
    # frames each (reset + final): frames 0..19, the ring keeps 13..19, so only episodes
    # 7, 8, 9 (frames 14..19) are complete: 3 sampleable transitions, not 4.
    buf = FrameReplayBuffer(4, (1, 1), stack=2)
    assert buf.n_frames == 7
    for e in range(10):
        f0, f1 = np.full((1, 1), 2 * e, np.uint8), np.full((1, 1), 2 * e + 1, np.uint8)
        buf.add(_stack_after([f0], 2), e, 0.0, _stack_after([f0, f1], 2), e % 2 == 0, e % 2)
    assert len(buf) == 3
    b = buf.batch_at(buf.valid_indices())
    assert b.actions.tolist() == [7, 8, 9]
    assert b.obs.flatten(1).tolist() == [[14, 14], [16, 16], [18, 18]]
    assert b.next_obs.flatten(1).tolist() == [[14, 15], [16, 17], [18, 19]]
    assert b.terminated.tolist() == [0.0, 1.0, 0.0]


def test_long_episode_wraparound_keeps_capacity():
    # capacity 4, stack 2 -> 7 frames; one 10-step episode writes frames 0..10, the ring
    # keeps 4..10; the last 4 transitions need frames 5..10: all 4 sampleable.
    buf = FrameReplayBuffer(4, (1, 1), stack=2)
    frames = [np.full((1, 1), 0, np.uint8)]
    for t in range(1, 11):
        obs = _stack_after(frames, 2)
        frames.append(np.full((1, 1), t, np.uint8))
        buf.add(obs, t, float(t), _stack_after(frames, 2), t == 10, False)
    assert len(buf) == 4 and buf.pos == 2 and buf.full
    b = buf.batch_at(buf.valid_indices())
    assert b.obs.flatten(1).tolist() == [[5, 6], [6, 7], [7, 8], [8, 9]]
    assert b.next_obs.flatten(1).tolist() == [[6, 7], [7, 8], [8, 9], [9, 10]]
    assert b.rewards.tolist() == [7.0, 8.0, 9.0, 10.0]


# ---------------------------------------------------------------------------
# 4. Memory bound
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1000, 100_000])
def test_memory_bound(n, record_property):
    buf = FrameReplayBuffer(capacity=n, frame_shape=(84, 84), stack=4)
    assert buf.frames.nbytes == (n + 5 + n // 20) * 84 * 84
    assert buf.frames.nbytes <= 1.1 * n * 84 * 84
    # per transition: 2 int64 frame indices + int64 action + f32 reward + f32 term + bool
    assert buf.nbytes == buf.frames.nbytes + 33 * n
    record_property("frame_replay_nbytes", buf.nbytes)
    print(f"FrameReplayBuffer(capacity={n}): nbytes={buf.nbytes} ({buf.nbytes / 2**20:.1f} MiB)")


# ---------------------------------------------------------------------------
# 5. Bad inputs
# ---------------------------------------------------------------------------


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="capacity.*0"):
        ReplayBuffer(0, (3,))
    with pytest.raises(ValueError, match="capacity.*0"):
        FrameReplayBuffer(0, (84, 84), 4)
    with pytest.raises(ValueError, match="stack.*0"):
        FrameReplayBuffer(10, (84, 84), 0)

    buf = ReplayBuffer(5, (3,))
    with pytest.raises(ValueError, match="empty"):
        buf.sample(1)
    for t in range(2):
        buf.add(*_vec_transition(t))
    with pytest.raises(ValueError, match="3.*only 2"):
        buf.sample(3)
    with pytest.raises(ValueError, match="shape"):
        buf.add(np.zeros(4), 0, 0.0, np.zeros(3), False, False)

    fbuf = FrameReplayBuffer(10, FRAME, 4)
    with pytest.raises(ValueError, match="empty"):
        fbuf.sample(1)


def test_zero_padded_first_obs_raises():
    env = _make_env(padding_type="zero")
    obs, _ = env.reset()
    next_obs, r, term, trunc, _ = env.step(0)
    buf = FrameReplayBuffer(10, FRAME, 4)
    with pytest.raises(ValueError, match="padding"):
        buf.add(obs, 0, r, next_obs, term, trunc)
    assert len(buf) == 0 and buf.frames_written == 0


def test_unchained_add_raises():
    env = _make_env()
    buf = FrameReplayBuffer(10, FRAME, 4)
    obs, _ = env.reset()
    next_obs, r, term, trunc, _ = env.step(0)
    buf.add(obs, 0, r, next_obs, term, trunc)
    obs2, _ = env.reset()  # reset without marking the previous transition terminal
    next2, r, term, trunc, _ = env.step(0)
    with pytest.raises(ValueError, match="chained"):
        buf.add(obs2, 0, r, next2, term, trunc)
    with pytest.raises(ValueError, match="uint8"):
        buf.add(next_obs.astype(np.float32), 0, 0.0, next2, False, False)


# ---------------------------------------------------------------------------
# 6. state_dict round trip
# ---------------------------------------------------------------------------


def _assert_batches_equal(a: Batch, b: Batch):
    for x, y in zip(a, b, strict=True):
        if x is None or y is None:  # a one-step batch's discount
            assert x is y is None
            continue
        assert x.dtype == y.dtype and torch.equal(x, y)


def test_state_dict_round_trip_vector():
    a = ReplayBuffer(5, (3,), seed=7)
    for t in range(8):
        a.add(*_vec_transition(t))
    b = ReplayBuffer(5, (3,), seed=123)
    b.load_state_dict(a.state_dict())
    assert (b.pos, b.full, len(b)) == (3, True, 5)
    for _ in range(3):
        _assert_batches_equal(a.sample(5), b.sample(5))


def test_state_dict_round_trip_frames():
    a = FrameReplayBuffer(20, FRAME, 4, seed=7)
    _run_episodes(a, check_every_add=False)
    sd = a.state_dict()
    b = FrameReplayBuffer(20, FRAME, 4, seed=99)
    b.load_state_dict(sd)
    assert (b.pos, b.full, len(b), b.oldest) == (a.pos, a.full, len(a), a.oldest)
    for _ in range(3):
        _assert_batches_equal(a.sample(8), b.sample(8))
    # both keep adding identically after the restore
    z = np.zeros((4, *FRAME), np.uint8)
    a.add(z, 1, 1.0, z, False, False)
    b.add(z, 1, 1.0, z, False, False)
    _assert_batches_equal(a.sample(8), b.sample(8))
    # state_dict holds copies: mutating the source buffer afterwards changes nothing.
    a.frames[:] = 0
    c = FrameReplayBuffer(20, FRAME, 4)
    c.load_state_dict(sd)
    assert np.array_equal(c.frames, sd["frames"]) and c.frames.any()
    with pytest.raises(ValueError, match="frames"):
        FrameReplayBuffer(21, FRAME, 4).load_state_dict(sd)


# ---------------------------------------------------------------------------
# n-step transitions (an extra beyond the brief)
# ---------------------------------------------------------------------------


def _nstep_vec(n_step: int, capacity: int = 10) -> ReplayBuffer:
    # Episode A: t = 0..3 with rewards 1, 2, 3, 4, terminated at t = 3. Episode B: t = 4, 5
    # with rewards 5, 6, truncated at t = 5. Then t = 6 (reward 7), the newest so far.
    buf = ReplayBuffer(capacity, (1,), seed=0, n_step=n_step, gamma=0.5)
    for t in range(7):
        buf.add([t], t % 2, float(t + 1), [t + 1], terminated=t == 3, truncated=t == 5)
    return buf


def test_n_step_returns_stop_at_episode_ends_and_at_the_newest_transition():
    b = _nstep_vec(3).batch_at(np.arange(7))
    # gamma 0.5, n 3, by hand:
    #   t=0: 1 + .5*2 + .25*3 = 2.75, next = s3 (next_obs of t=2), gamma^3, not terminal
    #   t=1: 2 + .5*3 + .25*4 = 4.5, window t=1..3 ends terminated: next s4, terminal
    #   t=2: 3 + .5*4 = 5, stops at the termination (t=3): gamma^2, terminal
    #   t=3: 4, gamma, terminal
    #   t=4: 5 + .5*6 = 8, stops at the truncation (t=5): next s6, gamma^2, bootstrapped
    #   t=5: 6, gamma, bootstrapped; t=6: 7, gamma (the newest: nothing after it yet)
    assert b.rewards.tolist() == [2.75, 4.5, 5.0, 4.0, 8.0, 6.0, 7.0]
    assert b.discount.tolist() == [0.125, 0.125, 0.25, 0.5, 0.25, 0.5, 0.5]
    assert b.next_obs[:, 0].tolist() == [3, 4, 4, 4, 6, 6, 7]
    assert b.terminated.tolist() == [0, 1, 1, 1, 0, 0, 0]
    assert b.obs[:, 0].tolist() == list(range(7)) and b.actions.tolist() == [0, 1, 0, 1, 0, 1, 0]
    # n_step = 1 keeps the one-step batch exactly, without a discount field
    one = _nstep_vec(1).batch_at(np.arange(7))
    assert one.discount is None and one.rewards.tolist() == [1, 2, 3, 4, 5, 6, 7]


def test_n_step_windows_follow_the_ring_across_its_wrap():
    # capacity 4, 7 adds: slots hold t = 4, 5, 6, 3 (pos 3). From t=3 (slot 3) the window
    # runs on through t=4, 5 (slots 0, 1) and stops at the truncation (t=5); from t=6
    # (slot 2) the next slot is pos: t=6 is the newest, a one-step window.
    buf = _nstep_vec(3, capacity=4)
    assert buf.pos == 3
    b = buf.batch_at(np.array([3, 0, 2]))
    assert b.obs[:, 0].tolist() == [3, 4, 6]
    assert b.rewards.tolist() == [4.0, 8.0, 7.0]  # t=3 terminated: its window is itself
    assert b.next_obs[:, 0].tolist() == [4, 6, 7]


def test_n_step_frame_buffer_rebuilds_next_obs_from_the_windows_last_transition():
    # stack 2, frames valued by their time: episode frames f0, f1, ..., f5, terminated at
    # t = 4 (its next_obs is [f4, f5]); gamma 0.5, n 2, rewards t + 1.
    buf = FrameReplayBuffer(100, (1, 1), stack=2, seed=0, n_step=2, gamma=0.5)
    f = lambda v: np.full((1, 1), v, dtype=np.uint8)  # noqa: E731
    obs = np.stack([f(0)] * 2)
    for t in range(5):
        nxt = np.concatenate([obs[1:], f(t + 1)[None]])
        buf.add(obs, 0, float(t + 1), nxt, terminated=t == 4, truncated=False)
        obs = nxt
    b = buf.batch_at(buf.valid_indices())
    assert b.obs.flatten(1).tolist() == [[0, 0], [0, 1], [1, 2], [2, 3], [3, 4]]
    # t=0: 1 + .5*2 = 2, next = next_obs of t=1 = [f1, f2]; ... t=3: 4 + .5*5 = 6.5, next
    # [f4, f5], terminal (t=4 in the window); t=4: 5, [f4, f5], terminal
    assert b.next_obs.flatten(1).tolist() == [[1, 2], [2, 3], [3, 4], [4, 5], [4, 5]]
    assert b.rewards.tolist() == [2.0, 3.5, 5.0, 6.5, 5.0]
    assert b.discount.tolist() == [0.25, 0.25, 0.25, 0.25, 0.5]
    assert b.terminated.tolist() == [0, 0, 0, 1, 1]


def test_n_step_agent_target_uses_the_batch_discount():
    from dqnlib.agent import DQNAgent
    from dqnlib.config import DQNConfig

    # A discount of 0 leaves the target at the return, exactly as a terminal transition does:
    # the same loss from two identical agents.
    x = torch.tensor([[0.1, -0.2], [0.3, 0.4]])
    kw = dict(obs=x, actions=torch.tensor([0, 1]), rewards=torch.tensor([1.0, 2.0]), next_obs=x)
    cfg = DQNConfig(hidden=(8,), batch_size=2, learning_starts=2, seed=3)
    a, b = DQNAgent((2,), 2, cfg), DQNAgent((2,), 2, cfg)
    zero = a.update(Batch(**kw, terminated=torch.zeros(2), discount=torch.zeros(2)))
    term = b.update(Batch(**kw, terminated=torch.ones(2)))
    assert zero == term


def test_bad_n_step_names_the_value():
    with pytest.raises(ValueError, match="n_step must be an integer >= 1, got 0"):
        ReplayBuffer(4, (1,), n_step=0)
    from dqnlib.config import DQNConfig

    with pytest.raises(ValueError, match="n_step=0 is out of range"):
        DQNConfig(n_step=0)


@pytest.mark.parametrize("capacity", [20, 200])
def test_n_step_frame_buffer_matches_a_reference_built_from_the_frame_stack_env(capacity):
    # The FrameStackObservation stream of the 1-step test, into a 3-step buffer; the reference
    # n-step values are built here from the recorded transitions in add order.
    gamma, n = 0.9, 3
    buf = FrameReplayBuffer(capacity, FRAME, stack=4, seed=0, n_step=n, gamma=gamma)
    ref, stored_frames = _run_episodes(buf, check_every_add=False)
    expected = _expected_sampleable(ref, stored_frames, capacity, buf.n_frames)
    b = buf.batch_at(buf.valid_indices())
    assert len(expected) == len(b.obs) > 0
    for row, k in enumerate(expected):
        ret, m = 0.0, 0
        while True:
            r = ref[k + m]
            ret += gamma**m * float(np.float32(r["reward"]))
            m += 1
            if r["terminated"] or r["truncated"] or m == n or k + m == len(ref):
                break
        last = ref[k + m - 1]
        assert np.array_equal(b.obs[row].numpy(), ref[k]["obs"])
        assert np.array_equal(b.next_obs[row].numpy(), last["next_obs"])
        assert float(b.rewards[row]) == pytest.approx(ret, rel=1e-6)
        assert float(b.discount[row]) == pytest.approx(gamma**m, rel=1e-6)
        assert float(b.terminated[row]) == float(last["terminated"])
        assert {last["episode"]} == set(b.next_obs[row, :, 0, 0].tolist())  # one episode


def _rgb_episodes(buffers, lengths=(5, 1, 7, 3), stack=3, frame=(2, 3, 3), seed=0):
    """Feed the same reset-padded stacks of random (H, W, C) frames to every buffer."""
    rng = np.random.default_rng(seed)
    for n in lengths:
        frames = [rng.integers(0, 256, frame, dtype=np.uint8)]
        for t in range(n):
            frames.append(rng.integers(0, 256, frame, dtype=np.uint8))
            obs, nxt = _stack_after(frames[:-1], stack), _stack_after(frames, stack)
            for buf in buffers:
                buf.add(obs, t % 2, float(t), nxt, t == n - 1, False)


@pytest.mark.parametrize("n_step", [1, 3])
def test_channels_first_stores_the_same_values_channel_first(n_step):
    """An RGB stack buffer with channels_first returns every batch of the plain buffer
    transposed to (B, stack, C, H, W): the same pixels, the same transitions."""
    kw = {"capacity": 12, "frame_shape": (2, 3, 3), "stack": 3, "n_step": n_step, "gamma": 0.5}
    plain, cf = (
        FrameReplayBuffer(**kw, seed=4),
        FrameReplayBuffer(**kw, seed=4, channels_first=True),
    )
    assert cf.stored_shape == (3, 2, 3) and cf.frames.shape[1:] == (3, 2, 3)
    _rgb_episodes([plain, cf])  # 16 transitions: the ring has wrapped
    assert plain.full and np.array_equal(plain.valid_indices(), cf.valid_indices())
    a, b = plain.batch_at(plain.valid_indices()), cf.batch_at(cf.valid_indices())
    assert b.obs.shape == (len(plain), 3, 3, 2, 3)
    assert torch.equal(b.obs, a.obs.permute(0, 1, 4, 2, 3))
    assert torch.equal(b.next_obs, a.next_obs.permute(0, 1, 4, 2, 3))
    for name in ("actions", "rewards", "terminated", "discount"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None and y is None) or torch.equal(x, y)
    # sampling draws the same slots (same seed)
    assert torch.equal(cf.sample(5).obs, plain.sample(5).obs.permute(0, 1, 4, 2, 3))
    # a state round trip, and a plain buffer's state refused with the field named
    again = FrameReplayBuffer(**kw, channels_first=True)
    again.load_state_dict(cf.state_dict())
    assert torch.equal(again.batch_at(again.valid_indices()).obs, b.obs)
    with pytest.raises(ValueError, match="'frames' has shape"):
        again.load_state_dict(plain.state_dict())


def test_channels_first_checks_chaining_and_needs_colour_frames():
    cf = FrameReplayBuffer(capacity=8, frame_shape=(2, 3, 3), stack=2, channels_first=True)
    f = [np.full((2, 3, 3), v, np.uint8) for v in range(3)]
    f[1][0, 1, 2] = 9  # not symmetric under a transposition
    cf.add(np.stack([f[0], f[0]]), 0, 0.0, np.stack([f[0], f[1]]), False, False)
    cf.add(np.stack([f[0], f[1]]), 0, 0.0, np.stack([f[1], f[2]]), False, False)  # chained
    with pytest.raises(ValueError, match="consecutive adds"):
        cf.add(np.stack([f[2], f[0]]), 0, 0.0, np.stack([f[0], f[1]]), False, False)
    with pytest.raises(ValueError, match=r"channels_first needs \(H, W, C\) frames"):
        FrameReplayBuffer(capacity=8, frame_shape=(84, 84), stack=4, channels_first=True)


# ---------------------------------------------------------------------------
# The Replay protocol
# ---------------------------------------------------------------------------


def _uniform(kind: str):
    if kind == "vector":
        buf = ReplayBuffer(5, (3,), seed=7)
        for t in range(8):
            buf.add(*_vec_transition(t))
        return buf
    buf = FrameReplayBuffer(20, FRAME, 4, seed=7)
    _run_episodes(buf, check_every_add=False)
    return buf


def _same_state(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        np.array_equal(a[k], b[k]) if isinstance(a[k], np.ndarray) else a[k] == b[k] for k in a
    )


@pytest.mark.parametrize("kind", ["vector", "frames"])
def test_uniform_buffers_implement_the_replay_protocol(kind):
    buf = _uniform(kind)
    assert isinstance(buf, Replay)
    assert (buf.capacity, buf.full) == ((5, True) if kind == "vector" else (20, True))
    assert not isinstance(object(), Replay)


@pytest.mark.parametrize("kind", ["vector", "frames"])
def test_a_uniform_buffers_set_step_and_after_update_change_nothing(kind):
    buf = _uniform(kind)
    twin = copy.deepcopy(buf)
    batch = buf.sample(4)
    _assert_batches_equal(batch, twin.sample(4))  # both rngs at the same place
    buf.set_step(10_000)
    assert buf.after_update(batch, torch.full((4,), 5.0)) is None
    buf.after_update(batch, None)  # what the agent leaves after a uniform batch
    assert _same_state(buf.state_dict(), twin.state_dict())
    _assert_batches_equal(buf.sample(4), twin.sample(4))  # and the draws go on alike
