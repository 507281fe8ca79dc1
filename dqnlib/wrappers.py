"""Small Gymnasium wrappers that are ours: action repeat with a frame count, a named discrete
action set over a Box action space, two training-only early stops (a run of negative rewards,
a tile left behind), and a fixed-seed reset.

Frame stacking, grayscale and resize use Gymnasium's own ``FrameStackObservation``,
``GrayscaleObservation`` and ``ResizeObservation``.

>>> import gymnasium as gym
>>> env = ActionRepeat(gym.make("CartPole-v1"), 3)
>>> _ = env.reset(seed=0)
>>> _, reward, _, _, info = env.step(0)
>>> reward, info["frames"]
(3.0, 3)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np


class ActionRepeat(gym.Wrapper):
    """Repeat each action ``repeats`` times, summing rewards; stop early on termination/truncation.

    Like Gymnasium 1.3's ``RepeatAction`` (which our ``gymnasium>=1.1`` floor may lack), and it
    also reports the env frames actually executed as ``info["frames"]``, so logs count frames.

    With ``skip_render=True`` and an env that can defer its observation render
    (:class:`dqnlib.fast_carracing.DeferredRender`: CarRacing renders every physics frame), only
    the frame the agent sees is rendered: the last of the repeat, or the one where the episode
    ended inside it. The observation is byte-identical; the hidden renders are skipped. It falls
    back to rendering every frame when a render mode is set (videos) or when a wrapper between
    this one and the env rewrites observations (put observation wrappers outside the repeat).
    """

    def __init__(self, env: gym.Env, repeats: int, skip_render: bool = False):
        if not (isinstance(repeats, int | np.integer) and repeats >= 1):
            raise ValueError(f"action_repeat={repeats!r} is not allowed: must be an integer >= 1")
        super().__init__(env)
        self.repeats = int(repeats)
        self._deferrable = None
        if skip_render and getattr(env.unwrapped, "supports_deferred_render", False):
            inner = env
            while isinstance(inner, gym.Wrapper) and not isinstance(inner, gym.ObservationWrapper):
                inner = inner.env
            if not isinstance(inner, gym.Wrapper):  # reached the env: nothing rewrites obs
                self._deferrable = env.unwrapped

    @property
    def skips_render(self) -> bool:
        """Whether hidden frames are actually skipped (see the class docstring)."""
        return self._deferrable is not None

    def step(self, action):
        total = 0.0
        frames = 0
        base = self._deferrable
        if base is not None:
            base.defer_render = True
        try:
            for _ in range(self.repeats):
                obs, reward, terminated, truncated, info = self.env.step(action)
                total += float(reward)
                frames += 1
                if terminated or truncated:
                    break
        finally:
            if base is not None:
                base.defer_render = False
        if base is not None:
            obs = base.render_deferred()  # the one frame the agent sees
        info = dict(info)
        info["frames"] = frames
        return obs, total, terminated, truncated, info


class DiscreteActionSet(gym.ActionWrapper):
    """Expose a list of continuous actions as ``Discrete(len(actions))``.

    >>> env = gym.make("MountainCarContinuous-v0")
    >>> env = DiscreteActionSet(env, [[-1.0], [0.0], [1.0]])
    >>> env.action_space, env.action(2)
    (Discrete(3), array([1.], dtype=float32))
    """

    def __init__(self, env: gym.Env, actions: Sequence[Sequence[float]]):
        super().__init__(env)
        space = env.action_space
        if not isinstance(space, gym.spaces.Box):
            raise TypeError(f"DiscreteActionSet needs a Box action space, got {space}")
        table = np.asarray(actions, dtype=space.dtype)
        if table.ndim != 2 or table.shape[0] == 0 or table.shape[1:] != space.shape:
            raise ValueError(
                f"actions must be a non-empty list of vectors of shape {space.shape}, "
                f"got array of shape {table.shape}"
            )
        if np.any(table < space.low) or np.any(table > space.high):
            raise ValueError(f"actions outside the bounds [{space.low}, {space.high}]: {table}")
        self.table = table
        self.action_space = gym.spaces.Discrete(len(table))

    def action(self, action: int) -> np.ndarray:
        return self.table[int(action)]


class NegativeRewardTermination(gym.Wrapper):
    """Training-only early stop: truncate after ``patience`` consecutive steps with reward < 0.

    The first ``grace`` steps of an episode never count (CarRacing's camera zooms in first). It
    truncates rather than terminates: the car is not in a terminal state, so targets still
    bootstrap. Sets ``info["early_stop"] = True`` when it fires. Never use it at evaluation.
    """

    def __init__(self, env: gym.Env, patience: int, grace: int = 0):
        if not (isinstance(patience, int) and patience >= 1):
            raise ValueError(f"early_stop_patience={patience!r} must be an integer >= 1")
        super().__init__(env)
        self.patience = patience
        self.grace = grace
        self._t = 0
        self._bad = 0

    def reset(self, **kwargs):
        self._t = 0
        self._bad = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._t += 1
        self._bad = self._bad + 1 if (reward < 0 and self._t > self.grace) else 0
        if self._bad >= self.patience and not (terminated or truncated):
            truncated = True
            info = dict(info)
            info["early_stop"] = True
        return obs, reward, terminated, truncated, info


class TileSkipTermination(gym.Wrapper):
    """Training-only, CarRacing: terminate the episode when the car leaves a tile behind.

    CarRacing-v3 ends an episode early only when every tile is visited: its lap check (the
    start tile touched with more than ``lap_complete_percent`` of the tiles) runs only when a
    tile is visited for the first time, and reset already marks the start tile visited
    (Gymnasium issue #1269). So at the test a lap that skips one tile (a corner cut, a spin off
    the road) drives on into a second lap until the 1000-frame limit, losing the time penalty
    of the frames left. With this wrapper such a skip ends the training episode as terminal
    (no bootstrap): it costs the agent all the reward to come, which teaches it to keep every
    tile. The reward is unchanged.

    The car's progress is the furthest tile it has reached going forward (tile indices follow
    the driving direction; reset leaves tiles 0 and 1 visited). A step that newly visits a tile
    up to half a lap ahead of it moves it there; if a tile in between is still unvisited, the
    episode terminates and ``info["tile_skip"]`` is the number left behind. Tiles visited going
    backwards (the car turned round) move nothing. Never use it at evaluation.
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self._front = 0
        self._seen = np.zeros(0, bool)

    def _visited(self) -> np.ndarray:
        road = self.env.unwrapped.road
        return np.fromiter((t.road_visited for t in road), bool, count=len(road))

    def reset(self, **kwargs):
        out = self.env.reset(**kwargs)
        self._seen = v = self._visited()
        # the start: the last tile of the visited run from tile 0
        self._front = int(np.argmin(v)) - 1 if not v.all() else len(v) - 1
        self._front = max(self._front, 0)
        return out

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        v = self._visited()
        n = len(v)
        ahead = (np.arange(n) - self._front) % n  # tiles forward from the front
        new = v & ~self._seen
        self._seen = v
        reach = ahead[new & (ahead <= n // 2)]
        if reach.size:
            far = int(reach.max())
            between = (self._front + np.arange(1, far)) % n
            left = int((~v[between]).sum())
            self._front = (self._front + far) % n
            if left and not (terminated or truncated):
                terminated = True
                info = dict(info)
                info["tile_skip"] = left
        return obs, reward, terminated, truncated, info


class FixedSeedReset(gym.Wrapper):
    """Every reset uses one seed: the same CarRacing track each episode (the brief's easy case)."""

    def __init__(self, env: gym.Env, seed: int):
        super().__init__(env)
        self.fixed_seed = int(seed)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        return self.env.reset(seed=self.fixed_seed, options=options)
