"""The CarRacing factory and our wrappers, against hand-worked numbers."""

import gymnasium as gym
import numpy as np
import pytest

from dqnlib.carracing import (
    ACTION_SETS,
    action_labels,
    eval_env_config,
    evaluate_carracing,
    make_carracing,
)
from dqnlib.wrappers import ActionRepeat, DiscreteActionSet, NegativeRewardTermination


class Scripted(gym.Env):
    """Rewards from a list, one per step; terminates when the list runs out."""

    observation_space = gym.spaces.Box(0, 1000, (1,), np.float32)
    action_space = gym.spaces.Box(-1, 1, (2,), np.float32)

    def __init__(self, rewards):
        self.rewards = list(rewards)
        self.actions = []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self.actions.append(np.asarray(action).copy())
        r = self.rewards[self.t]
        self.t += 1
        return np.full(1, self.t, np.float32), r, self.t == len(self.rewards), False, {}


def test_action_repeat_sums_rewards_and_stops_on_termination():
    env = ActionRepeat(Scripted([1.0, 2.0, 4.0, 8.0, 16.0]), 3)
    env.reset()
    obs, r, term, _, info = env.step(np.zeros(2))
    assert (r, info["frames"], obs[0], term) == (7.0, 3, 3.0, False)  # 1 + 2 + 4
    obs, r, term, _, info = env.step(np.zeros(2))
    assert (r, info["frames"], obs[0], term) == (24.0, 2, 5.0, True)  # 8 + 16, then it ends
    with pytest.raises(ValueError, match="action_repeat=0"):
        ActionRepeat(Scripted([1.0]), 0)


def test_negative_reward_early_stop_after_patience_outside_grace():
    # rewards: - - (grace) then - - + - - -  with patience 3, grace 2
    rewards = [-1, -1, -1, -1, 1, -1, -1, -1, -1, -1]
    env = NegativeRewardTermination(Scripted(rewards), patience=3, grace=2)
    env.reset()
    flags = []
    for _ in range(8):
        _, _, term, trunc, info = env.step(np.zeros(2))
        flags.append((trunc, info.get("early_stop", False)))
        if trunc:
            break
    # Steps 1-2 are grace; 3-4 count 2 negatives, step 5 (+1) resets; 6, 7, 8 reach 3.
    assert len(flags) == 8 and flags[-1] == (True, True)
    assert not any(t for t, _ in flags[:-1])


def test_discrete_action_set_maps_indices_to_vectors():
    inner = Scripted([0.0] * 3)
    env = DiscreteActionSet(inner, [[0.5, -0.5], [1.0, 1.0]])
    env.reset()
    env.step(1)
    env.step(0)
    np.testing.assert_array_equal(inner.actions, [[1.0, 1.0], [0.5, -0.5]])
    assert env.action_space == gym.spaces.Discrete(2)
    with pytest.raises(ValueError, match="shape"):
        DiscreteActionSet(Scripted([0.0]), [[0.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="outside the bounds"):
        DiscreteActionSet(Scripted([0.0]), [[2.0, 0.0]])


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"frame_stack": 0}, "frame_stack=0"),
        ({"action_repeat": 1.5}, "action_repeat=1.5"),
        ({"action_set": "basic5"}, "needs continuous=True"),
        ({"continuous": True, "action_set": "turbo"}, "unknown action_set 'turbo'"),
        ({"resize": 200}, "resize=200"),
        ({"render_mode": "rgb"}, r"render_mode='rgb' must be None or one of \["),
    ],
)
def test_make_carracing_rejects_bad_values(kwargs, message):
    with pytest.raises(ValueError, match=message):
        make_carracing(**kwargs)


def test_action_labels_default_to_make_carracings_set_and_name_an_unknown_one():
    assert action_labels(True, None) == action_labels(True, "basic5")
    assert len(action_labels(True, None)) == len(ACTION_SETS["basic5"])
    with pytest.raises(ValueError, match="unknown action_set 'turbo'; valid"):
        action_labels(True, "turbo")


def test_make_carracing_takes_numpy_integers_as_ints():
    """np.int64 settings (e.g. from a numpy grid) pass the checks and must then work too:
    Gymnasium's FrameStackObservation and TimeLimit refuse numpy integers."""
    i = np.int64
    env = make_carracing(frame_stack=i(2), action_repeat=i(3), resize=i(48),
                         max_episode_steps=i(50), early_stop_patience=i(5))  # fmt: skip
    assert env.observation_space.shape == (2, 48, 48)
    env.reset(seed=0)
    _, _, _, trunc, _ = env.step(0)
    assert not trunc
    env.close()


def test_make_carracing_shapes_and_action_sets():
    env = make_carracing(frame_stack=3, action_repeat=2, crop_bar=True, resize=None)
    assert env.observation_space.shape == (3, 84, 96)  # 96 - 12 bar rows, no resize
    env = make_carracing(grayscale=False, frame_stack=2)
    assert env.observation_space.shape == (2, 84, 84, 3)
    for name, table in ACTION_SETS.items():
        env = make_carracing(continuous=True, action_set=name)
        assert env.action_space.n == len(table)


def test_same_track_ignores_the_reset_seed():
    env = make_carracing(same_track=7, frame_stack=1, action_repeat=1)
    a, _ = env.reset(seed=1)
    b, _ = env.reset(seed=2)
    free = make_carracing(frame_stack=1, action_repeat=1)
    c, _ = free.reset(seed=1)
    d, _ = free.reset(seed=2)
    assert np.array_equal(a, b) and not np.array_equal(c, d)


def test_eval_protocol_uses_disjoint_seeds_and_no_early_stop():
    cfg = eval_env_config({"name": "carracing", "early_stop_patience": 25, "same_track": 3}, True)
    assert cfg["early_stop_patience"] is None and cfg["same_track"] is None
    assert cfg["randomize"] is True and "name" not in cfg

    res = evaluate_carracing(lambda obs: 0, {"max_episode_steps": 8}, n_per_kind=2)
    seeds = res["static"]["seeds"] + res["randomized"]["seeds"]
    assert len(set(seeds)) == 4 and min(seeds) >= 10**9  # training seeds stay below 10**9
    # Doing nothing for 8 frames (2 decisions of 4 frames): the brief's reward is -0.1 per frame
    # plus 1000/N for each new tile of the N-tile track; a parked car touches only the start tiles.
    assert res["static"]["lengths"] == [2, 2]
    expected = []
    for kind, rand in (("static", False), ("randomized", True)):
        for seed in res[kind]["seeds"]:
            env = make_carracing(randomize=rand, max_episode_steps=8)
            env.reset(seed=seed)
            env.step(0)
            env.step(0)
            car = env.unwrapped  # the start position overlaps the first tiles
            expected.append(1000 / len(car.track) * car.tile_visited_count - 8 * 0.1)
    np.testing.assert_allclose(res["returns"], expected, atol=1e-6)
