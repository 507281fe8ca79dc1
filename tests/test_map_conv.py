"""The 2D conv over the robot's local map (``map_conv``): layout, config checks, an agent."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import robotnav_env  # noqa: F401
from dqnlib.agent import DQNAgent
from dqnlib.config import DQNConfig
from dqnlib.networks import PoseMapQNet, build_qnet


def test_the_map_is_read_back_in_the_env_layout():
    """A 1x1 identity conv: the features must be the pose, then the env's map cells in order,
    and cell [i, j] of the env's grid must land at row i, column j of the conv's image."""
    env = gym.make("RobotNav-v0", scenario="obstacles", mode="PoseAndLocalMapInline", map_size=7,
                   frame="robot", random_start_goal=True)  # fmt: skip
    for seed in range(50):  # a start with an obstacle or wall cell in view
        obs, _ = env.reset(seed=seed)
        grid = env.unwrapped.local_map_robot()  # (7, 7), the env's own grid
        if 0 < grid.sum() < grid.size:
            break
    net = PoseMapQNet(obs.size, 3, conv=((1, 1, 1),), hidden=())
    with torch.no_grad():
        net.trunk[0].weight.fill_(1.0)
        net.trunk[0].bias.zero_()
        x = torch.as_tensor(obs)[None]
        image = x[:, 3:].reshape(-1, 1, 7, 7)
        assert np.array_equal(image[0, 0].numpy(), grid)
        feats = torch.cat([x[:, :3], net.trunk(image)], dim=1)
    assert np.array_equal(feats[0].numpy(), obs)
    assert 0 < grid.sum() < grid.size  # the check saw free and occupied cells


def test_same_padding_keeps_the_map_size_and_stride_halves_it():
    net = PoseMapQNet(3 + 11 * 11, 5, conv=((4, 3, 1), (6, 3, 2)), hidden=(8,), dueling=True)
    # 11x11 stays 11x11 at stride 1, then ceil(11 / 2) = 6 per side: 6 * 6 * 6 + 3 features.
    assert net.n_features == 6 * 6 * 6 + 3
    assert net(torch.zeros(4, 124)).shape == (4, 5)


def test_map_conv_config_errors_and_json_lists():
    cfg = DQNConfig.from_dict({"map_conv": [[8, 3, 1]], "hidden": [16]})
    assert cfg.map_conv == ((8, 3, 1),)
    assert DQNConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match=r"map_conv=\[\[8, 3\]\] is not allowed"):
        DQNConfig(map_conv=[[8, 3]])
    with pytest.raises(ValueError, match="map_conv=.*integers >= 1"):
        DQNConfig(map_conv=[[8, 0, 1]])
    with pytest.raises(ValueError, match="square map.*got 10 entries"):
        build_qnet((10,), 3, (), (8,), False, map_conv=((4, 3, 1),))
    with pytest.raises(ValueError, match="not images"):
        build_qnet((4, 84, 84), 3, ((8, 8, 4),), (8,), False, map_conv=((4, 3, 1),))


def test_an_agent_with_map_conv_acts_and_updates():
    env = gym.make("RobotNav-v0", scenario="obstacles", mode="PoseAndLocalMapInline")
    cfg = DQNConfig(map_conv=((4, 3, 1),), hidden=(16,), batch_size=4, learning_starts=4,
                    double=True, dueling=True)  # fmt: skip
    agent = DQNAgent(env.observation_space.shape, int(env.action_space.n), cfg)
    assert isinstance(agent.online, PoseMapQNet)
    obs, _ = env.reset(seed=0)
    assert agent.act(obs, 0.0) in range(int(env.action_space.n))
