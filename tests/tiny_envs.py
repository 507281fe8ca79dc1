"""Tiny envs the tests share (not a test module)."""

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import FrameStackObservation


class TinyPixels(gym.Env):
    """6x6 uint8 frames whose value is the time step; episodes of 7 steps."""

    observation_space = gym.spaces.Box(0, 255, (6, 6), np.uint8)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._frame(), {}

    def _frame(self):
        return np.full((6, 6), 10 * self.t + int(self.np_random.integers(5)), np.uint8)

    def step(self, action):
        self.t += 1
        return self._frame(), float(action), self.t >= 7, False, {}


def pixels_env():
    """TinyPixels behind a 2-frame FrameStackObservation."""
    return FrameStackObservation(TinyPixels(), 2)
