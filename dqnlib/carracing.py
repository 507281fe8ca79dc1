"""CarRacing-v3: the brief's flags in one factory, the action sets, the 10-scenario protocol.

The brief's flags map to keyword arguments of :func:`make_carracing`:
``UseContinuousControl`` -> ``continuous``, ``UseRandomize`` -> ``randomize``; the number of stacked
frames and the action repeat are ``frame_stack`` and ``action_repeat``.

>>> env = make_carracing(frame_stack=2, action_repeat=2)
>>> env.observation_space.shape, env.action_space
((2, 84, 84), Discrete(5))
>>> obs, info = env.reset(seed=0)
>>> obs.dtype
dtype('uint8')
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .checks import check_bool, check_choice, check_int, is_int
from .evaluate import eval_seeds, evaluate
from .wrappers import (
    ActionRepeat,
    DiscreteActionSet,
    FixedSeedReset,
    NegativeRewardTermination,
    TileSkipTermination,
)

DISCRETE_ACTIONS = ("nothing", "right", "left", "gas", "brake")
"""Gymnasium's order for ``continuous=False``: steer +-0.6, gas 0.2, brake 0.8 inside the env."""

# Gentler than full strength: half gas, and steering with a little gas so the car keeps moving
# in turns.
_SMOOTH7 = [
    [0, 0, 0],
    [0, 0.5, 0],
    [0, 0, 0.6],
    [-0.6, 0.2, 0],
    [0.6, 0.2, 0],
    [-1, 0, 0],
    [1, 0, 0],
]

# Named discrete sets over the continuous [steer, gas, brake] (steer -1 = left, +1 = right).
ACTION_SETS: dict[str, list[list[float]]] = {
    # The discrete env's five actions, but at the continuous env's full strength.
    "basic5": [[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, 0, 0.8]],
    "smooth7": _SMOOTH7,
    # smooth7 plus full gas (at half gas the 1000-frame time limit ends most laps unfinished).
    "race8": [_SMOOTH7[0], [0, 1, 0], *_SMOOTH7[1:]],
    # 3 steer x {gas, coast, brake}.
    "grid9": [
        [s, g, b] for s in (-1.0, 0.0, 1.0) for (g, b) in ((0.5, 0.0), (0.0, 0.0), (0.0, 0.6))
    ],
}

DEFAULTS: dict[str, Any] = {
    "continuous": False,
    "action_set": None,
    "randomize": False,
    "same_track": None,
    "frame_stack": 4,
    "action_repeat": 4,
    "grayscale": True,
    "resize": 84,
    "crop_bar": False,
    "early_stop_patience": None,
    "early_stop_grace": 12,
    "tile_skip_stop": False,
    "fast": True,
    "render_skip": True,
    "lap_complete_percent": 0.95,
    "max_episode_steps": 1000,
}

BAR_ROWS = 12
"""The bottom rows of the 96x96 frame hold the indicator bar (speed, ABS, steering, gyro)."""


def action_labels(continuous: bool, action_set: str | None) -> list[str]:
    """Human-readable labels of the agent's actions, for plots and tables.

    >>> action_labels(False, None)
    ['nothing', 'right', 'left', 'gas', 'brake']
    >>> action_labels(True, "basic5")[1]
    'steer +1.0 gas 0.0 brake 0.0'
    """
    if not continuous:
        return list(DISCRETE_ACTIONS)
    action_set = action_set or "basic5"  # make_carracing's default
    if action_set not in ACTION_SETS:
        raise ValueError(f"unknown action_set {action_set!r}; valid: {list(ACTION_SETS)}")
    return [f"steer {s:+.1f} gas {g:.1f} brake {b:.1f}" for s, g, b in ACTION_SETS[action_set]]


def make_carracing(
    *,
    continuous: bool = False,
    action_set: str | None = None,
    randomize: bool = False,
    same_track: int | None = None,
    frame_stack: int = 4,
    action_repeat: int = 4,
    grayscale: bool = True,
    resize: int | None = 84,
    crop_bar: bool = False,
    early_stop_patience: int | None = None,
    early_stop_grace: int = 12,
    tile_skip_stop: bool = False,
    fast: bool = True,
    render_skip: bool = True,
    lap_complete_percent: float = 0.95,
    max_episode_steps: int = 1000,
    render_mode: str | None = None,
) -> gym.Env:
    """CarRacing-v3, preprocessed and wrapped for DQN.

    Args:
        continuous: the brief's UseContinuousControl. False: the env's own 5 discrete actions
            (0 nothing, 1 right, 2 left, 3 gas, 4 brake). True: the continuous env, driven through
            the discrete ``action_set``.
        action_set: with ``continuous=True``, a name in ``ACTION_SETS`` (default 'basic5');
            must be None when ``continuous=False``.
        randomize: the brief's UseRandomize: the env's ``domain_randomize`` (new colours every
            episode).
        same_track: a seed: every episode resets with it, so the track never changes (the brief's
            easy case). None: a new track per episode.
        frame_stack: consecutive frames per observation (Gymnasium's FrameStackObservation).
        action_repeat: env frames per decision; rewards are summed, and the repeat stops early on
            termination or truncation.
        grayscale: convert RGB to one luminance channel (Gymnasium's GrayscaleObservation).
        resize: square side to resize to (Gymnasium's ResizeObservation), or None to keep 96.
        crop_bar: drop the bottom ``BAR_ROWS`` rows (indicator bar) before resizing.
        early_stop_patience: training only: truncate an episode after this many consecutive
            decisions with negative reward (None: off). Keep it off for evaluation.
        early_stop_grace: decisions at the start of an episode that never count towards it.
        tile_skip_stop: training only: terminate an episode when the car leaves a tile behind
            unvisited (dqnlib.wrappers.TileSkipTermination: CarRacing-v3 ends a lap early only
            with every tile visited). Keep it off for evaluation.
        fast: use the pixel-identical vectorized renderer (falls back to stock with a warning if
            the installed Gymnasium's CarRacing is not the one it was written against).
        render_skip: render only the frames the agent sees (the last of each action repeat,
            or the frame where the episode ends): byte-identical observations, fewer renders.
            Off automatically when ``render_mode`` is set, so videos get every frame.
        lap_complete_percent: CarRacing's own setting.
        max_episode_steps: the time limit in env frames (CarRacing-v3's 1000).
        render_mode: None, or 'rgb_array' for videos.

    Returns:
        The env: observations ``(frame_stack, H, W)`` uint8 (grayscale) or
        ``(frame_stack, H, W, 3)``; actions ``Discrete(n)``.

    Raises:
        ValueError: an invalid value or combination, naming it.
    """
    settings = _checked_settings(
        continuous=continuous,
        action_set=action_set,
        randomize=randomize,
        same_track=same_track,
        frame_stack=frame_stack,
        action_repeat=action_repeat,
        grayscale=grayscale,
        resize=resize,
        crop_bar=crop_bar,
        early_stop_patience=early_stop_patience,
        early_stop_grace=early_stop_grace,
        tile_skip_stop=tile_skip_stop,
        fast=fast,
        render_skip=render_skip,
        lap_complete_percent=lap_complete_percent,
        max_episode_steps=max_episode_steps,
        render_mode=render_mode,
    )
    return _wrapped(**settings)


def _checked_settings(**s: Any) -> dict[str, Any]:
    """make_carracing's arguments, checked (a ValueError naming the first bad one) and
    converted to plain Python types (numpy integers pass; Gymnasium's wrappers want ints)."""
    for name in ("continuous", "randomize", "grayscale", "crop_bar", "fast", "render_skip",
                 "tile_skip_stop"):  # fmt: skip
        s[name] = check_bool(name, s[name])  # the string "False" would be truthy
    for name, lo in (("frame_stack", 1), ("action_repeat", 1), ("early_stop_grace", 0),
                     ("max_episode_steps", 1)):  # fmt: skip
        s[name] = check_int(name, s[name], lo)
    if s["early_stop_patience"] is not None:
        s["early_stop_patience"] = check_int("early_stop_patience", s["early_stop_patience"], 1)
    same_track = s["same_track"]
    if same_track is not None and not (is_int(same_track) and same_track >= 0):
        raise ValueError(f"same_track={same_track!r} must be an integer seed >= 0 or None")
    s["same_track"] = None if same_track is None else int(same_track)
    lap = s["lap_complete_percent"]
    if not (isinstance(lap, int | float) and not isinstance(lap, bool) and 0 < lap <= 1):
        raise ValueError(f"lap_complete_percent={lap!r} is not allowed: a number in (0, 1]")
    action_set = s["action_set"]
    if action_set is not None and not isinstance(action_set, str):
        raise ValueError(f"action_set={action_set!r} must be a name in {list(ACTION_SETS)}")
    from gymnasium.envs.box2d.car_racing import CarRacing

    modes = CarRacing.metadata["render_modes"]
    if s["render_mode"] is not None and s["render_mode"] not in modes:
        raise ValueError(f"render_mode={s['render_mode']!r} must be None or one of {modes}")
    if not s["continuous"] and action_set is not None:
        raise ValueError(
            f"action_set={action_set!r} needs continuous=True (the discrete env has its own 5)"
        )
    if s["continuous"]:
        s["action_set"] = check_choice("action_set", action_set or "basic5", ACTION_SETS)
    resize = s["resize"]
    if resize is not None and not (is_int(resize) and 8 <= resize <= 96):
        raise ValueError(f"resize={resize!r} is not allowed: an integer in [8, 96] or None")
    s["resize"] = None if resize is None else int(resize)
    return s


def _wrapped(
    *,
    continuous: bool,
    action_set: str | None,
    randomize: bool,
    same_track: int | None,
    frame_stack: int,
    action_repeat: int,
    grayscale: bool,
    resize: int | None,
    crop_bar: bool,
    early_stop_patience: int | None,
    early_stop_grace: int,
    tile_skip_stop: bool,
    fast: bool,
    render_skip: bool,
    lap_complete_percent: float,
    max_episode_steps: int,
    render_mode: str | None,
) -> gym.Env:
    """CarRacing-v3 inside make_carracing's wrappers, for checked settings."""
    from .fast_carracing import make_car_racing_env

    env = make_car_racing_env(
        fast=fast,
        continuous=continuous,
        domain_randomize=randomize,
        lap_complete_percent=lap_complete_percent,
        render_mode=render_mode,
        max_episode_steps=max_episode_steps,
    )
    if same_track is not None:
        env = FixedSeedReset(env, same_track)
    if continuous:
        env = DiscreteActionSet(env, ACTION_SETS[action_set])
    # The repeat sits inside the observation wrappers: they are pure functions of one frame, so
    # applying them to the last frame of each repeat only is the same, and the env can then skip
    # rendering the hidden frames.
    env = ActionRepeat(env, action_repeat, skip_render=render_skip)
    if crop_bar:
        h = 96 - BAR_ROWS
        env = gym.wrappers.TransformObservation(
            env,
            lambda o: o[:h],
            gym.spaces.Box(0, 255, (h, 96, 3), np.uint8),
        )
    if grayscale:
        env = gym.wrappers.GrayscaleObservation(env)
    if resize is not None and resize != env.observation_space.shape[0]:
        env = gym.wrappers.ResizeObservation(env, (resize, resize))
    if early_stop_patience is not None:
        env = NegativeRewardTermination(env, early_stop_patience, early_stop_grace)
    if tile_skip_stop:
        env = TileSkipTermination(env)
    return gym.wrappers.FrameStackObservation(env, frame_stack)


def eval_env_config(env_config: dict[str, Any], randomize: bool) -> dict[str, Any]:
    """The evaluation twin of a training config: new tracks, no early stops, given colours."""
    cfg = {**env_config, "randomize": randomize, "same_track": None, "early_stop_patience": None,
           "tile_skip_stop": False}  # fmt: skip
    cfg.pop("name", None)
    return cfg


def evaluate_carracing(
    policy: Any,
    env_config: dict[str, Any] | None = None,
    n_per_kind: int = 5,
    seed_offset: int = 0,
    progress: bool = False,
) -> dict[str, Any]:
    """The brief's protocol: ``n_per_kind`` random tracks with static colours, then as many random
    tracks with random colours; greedy policy, full 1000-frame episodes, no early stop, seeds
    disjoint from training. ``n_per_kind=5`` gives the 10 scenarios; use 50 for a larger check.

    Returns:
        ``{"static": {...}, "randomized": {...}, "returns", "mean", "std"}``: per kind the seeds,
        returns and lengths of :func:`dqnlib.evaluate.evaluate`; overall over all episodes.
    """
    env_config = dict(env_config or {})
    out: dict[str, Any] = {"protocol": f"{n_per_kind} static + {n_per_kind} randomized tracks"}
    for i, (kind, rand) in enumerate((("static", False), ("randomized", True))):
        seeds = eval_seeds(n_per_kind, offset=seed_offset + i * n_per_kind)
        cfg = eval_env_config(env_config, rand)
        out[kind] = evaluate(
            policy, lambda cfg=cfg: make_carracing(**cfg), seeds, progress=progress
        )
    allr = out["static"]["returns"] + out["randomized"]["returns"]
    out["returns"] = allr
    out["mean"] = float(np.mean(allr))
    out["std"] = float(np.std(allr))
    return out
