"""TileSkipTermination: a training episode ends (terminated) when the car leaves a tile behind.

A fake track of 20 tiles whose ``step(action)`` visits the tiles the action lists, as the car
would by touching them; reset leaves tiles 0 and 1 visited, as CarRacing-v3's does.
"""

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

from dqnlib.carracing import eval_env_config, make_carracing
from dqnlib.wrappers import TileSkipTermination

N = 20


class FakeTrack(gym.Env):
    observation_space = gym.spaces.Discrete(1)
    action_space = gym.spaces.Discrete(1)

    def __init__(self, n=N):
        self.road = [SimpleNamespace(road_visited=False, idx=i) for i in range(n)]

    def reset(self, *, seed=None, options=None):
        for t in self.road:
            t.road_visited = t.idx in (0, 1)
        return 0, {}

    def step(self, tiles):
        for i in tiles:
            self.road[i].road_visited = True
        done = all(t.road_visited for t in self.road)  # CarRacing's all-tiles termination
        return 0, 1.0, done, False, {}


def drive(steps, n=N):
    """The (terminated, tile_skip) of each step of one episode."""
    env = TileSkipTermination(FakeTrack(n))
    env.reset()
    out = []
    for tiles in steps:
        _, reward, term, trunc, info = env.step(tiles)
        assert reward == 1.0 and not trunc  # the reward is left as it is
        out.append((term, info.get("tile_skip")))
        if term:
            break
    return out


def test_a_full_lap_tile_by_tile_ends_only_with_the_last_tile():
    out = drive([[i] for i in range(2, N)])
    assert out[:-1] == [(False, None)] * (N - 3)
    assert out[-1] == (True, None)  # the env's own all-tiles end, not a skip


def test_several_tiles_in_one_step_are_no_skip():
    assert drive([[2, 3, 4], [5, 6], [7]]) == [(False, None)] * 3


def test_a_jump_over_two_tiles_terminates_and_counts_them():
    assert drive([[2], [3], [6]]) == [(False, None), (False, None), (True, 2)]


def test_tiles_reached_backwards_move_nothing_and_are_no_skip():
    # the car turns round at the start (tiles 19, 18), then drives the lap the right way
    out = drive([[N - 1], [N - 2], *([i] for i in range(2, N - 2))])
    assert all(t == (False, None) for t in out[:-1]) and out[-1] == (True, None)


def test_going_back_for_a_missed_tile_is_too_late():
    # a tile left behind ends the episode at once: no second chance to pick it up
    assert drive([[2], [4], [3]]) == [(False, None), (True, 1)]


def test_reset_starts_the_count_again():
    env = TileSkipTermination(FakeTrack())
    env.reset()
    assert env.step([2, 3])[2] is False
    env.reset()  # back at tiles 0, 1: tile 2 again is progress, not a jump back
    assert env.step([2])[2] is False
    assert env.step([4])[4]["tile_skip"] == 1


def test_make_carracing_adds_it_for_training_and_the_evaluation_twin_drops_it():
    def wrappers(env):
        names = []
        while isinstance(env, gym.Wrapper):
            names.append(type(env).__name__)
            env = env.env
        return names

    assert "TileSkipTermination" in wrappers(make_carracing(tile_skip_stop=True))
    assert "TileSkipTermination" not in wrappers(make_carracing())
    cfg = eval_env_config({"tile_skip_stop": True, "early_stop_patience": 25}, False)
    assert cfg["tile_skip_stop"] is False and cfg["early_stop_patience"] is None
    assert "TileSkipTermination" not in wrappers(make_carracing(**cfg))
    with pytest.raises(ValueError, match="tile_skip_stop='yes'"):
        make_carracing(tile_skip_stop="yes")


def test_on_the_real_track_a_corner_cut_is_caught():
    """CarRacing-v3 itself: reset leaves tiles 0 and 1 visited (the bug the wrapper answers),
    and marking a tile ahead visited as if the car had cut to it ends the next step."""
    env = make_carracing(continuous=True, action_set="race8", tile_skip_stop=True)
    env.reset(seed=3)
    road = env.unwrapped.road
    assert [t.idx for t in road if t.road_visited] == [0, 1]
    road[10].road_visited = True  # tiles 2..9 left behind
    _, _, term, _, info = env.step(0)
    visited = np.array([t.road_visited for t in road])
    assert term and info["tile_skip"] == int((~visited[2:10]).sum()) > 0


class ThreeSteps(gym.Env):
    """Episodes of 3 steps; the last one ends as ``how`` says."""

    observation_space = gym.spaces.Box(-1, 1, (4,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, how):
        self.how, self.t = how, 0

    def reset(self, *, seed=None, options=None):
        self.t = 0
        return np.zeros(4, np.float32), {}

    def step(self, action):
        self.t += 1
        end = self.t == 3
        info = {self.how: 1} if end and self.how else {}
        trunc = end and self.how == "early_stop"
        return np.zeros(4, np.float32), 1.0, end and not trunc, trunc, info


@pytest.mark.parametrize("how, code", [(None, 0), ("early_stop", 1), ("tile_skip", 2)])
def test_the_episode_log_says_which_stop_ended_an_episode(tmp_path, how, code):
    from dqnlib.config import preset
    from dqnlib.runs import read_episodes
    from dqnlib.train import train

    cfg = preset("dqn", hidden=(8,), learning_starts=100, buffer_size=200, batch_size=8)
    train(ThreeSteps(how), cfg, 9, tmp_path / "run", env_config={"name": "three"},
          progress=False, log=lambda *_: None)  # fmt: skip
    rows = read_episodes(tmp_path / "run")
    assert [r["early_stop"] for r in rows] == [code] * 3
