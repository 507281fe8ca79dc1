"""RobotNav parameters: robot and task constants, action sets, observation modes, argument checks.

The env, its drawing and its winnability check all import from here (and this module only
from :mod:`robotnav_env.scenarios`), so they share one value of each constant.

>>> wheel_speeds(*ROTATE_ACTIONS[3])  # turning on the spot: the wheels turn opposite ways
(-0.6, 0.6)
"""

from __future__ import annotations

import enum
import math
import numbers

import numpy as np

from .scenarios import Scenario, clearance

__all__ = [
    "ACTION_SETS",
    "CLEARANCE_MARGIN",
    "COLLISION_REWARD",
    "CREEP_ACTIONS",
    "DEFAULT_ACTIONS",
    "DISTANCE_SCALE",
    "DT",
    "FRAMES",
    "GOAL_RADIUS",
    "GOAL_REWARD",
    "MAX_EPISODE_STEPS",
    "MAX_WHEEL_SPEED",
    "MIN_START_GOAL_DISTANCE",
    "Modes",
    "PHYSICS_SUBSTEPS",
    "ROBOT_RADIUS",
    "ROTATE_ACTIONS",
    "WALL_THICKNESS",
    "WHEEL_BASE",
    "as_mode",
    "check_bool",
    "check_int",
    "check_point",
    "check_positive",
    "check_real",
    "validate_actions",
    "wheel_speeds",
    "wrap_angle",
]

# --- robot and simulation constants -------------------------------------------------------
ROBOT_RADIUS = 0.25  # m, radius of the circular robot body
WHEEL_BASE = 0.4  # m, distance between the left and right wheel
MAX_WHEEL_SPEED = 1.5  # m/s, limit on |wheel rim speed| for every action
DT = 0.1  # s, control time step (one env.step)
PHYSICS_SUBSTEPS = 10  # pymunk steps per control step (sub-step DT/10 = 0.01 s, 1 cm at 1 m/s)
WALL_THICKNESS = 1.0  # m, thickness of the border walls (they lie outside the world rectangle)
CLEARANCE_MARGIN = 0.05  # m, extra gap required between a start/goal robot disc and obstacles

# --- task defaults ---------------------------------------------------------------------------
GOAL_RADIUS = 0.4  # m, the goal is reached when the robot centre is closer than this
DISTANCE_SCALE = 0.01  # 1/m, per-step reward is -DISTANCE_SCALE * distance_to_goal
COLLISION_REWARD = -100.0  # reward of the (terminating) step in which the robot hits something
GOAL_REWARD = 100.0  # reward of the (terminating) step in which the goal is reached
MAX_EPISODE_STEPS = 500  # TimeLimit used by the registered "RobotNav-v0"
MIN_START_GOAL_DISTANCE = 3.0  # m, minimum start-goal distance when sampling them at random

DEFAULT_ACTIONS: tuple[tuple[float, float], ...] = (
    (1.0, 0.0),  # 0: forward at 1 m/s
    (1.0, 1.5),  # 1: forward while turning left at 1.5 rad/s
    (1.0, -1.5),  # 2: forward while turning right at 1.5 rad/s
)
"""Default discrete actions (the brief's three) as ``(v, omega)`` pairs in (m/s, rad/s)."""

ROTATE_ACTIONS: tuple[tuple[float, float], ...] = DEFAULT_ACTIONS + (
    (0.0, 3.0),  # 3: turn left on the spot at 3 rad/s
    (0.0, -3.0),  # 4: turn right on the spot at 3 rad/s
)
"""The brief's three actions plus turning on the spot both ways (``actions="rotate"``)."""

CREEP_ACTIONS: tuple[tuple[float, float], ...] = DEFAULT_ACTIONS + (
    (0.25, 2.5),  # 3: creep forward at 0.25 m/s turning left at 2.5 rad/s (radius 0.1 m)
    (0.25, -2.5),  # 4: the same to the right
)
"""The brief's three actions plus slow, tight turns (``actions="creep"``): the robot can turn
round almost on the spot but never stands still, so alternating left and right is no
stationary loop."""

ACTION_SETS: dict[str, tuple[tuple[float, float], ...]] = {
    "default": DEFAULT_ACTIONS,
    "rotate": ROTATE_ACTIONS,
    "creep": CREEP_ACTIONS,
}
"""Named action sets accepted by ``actions=``."""

FRAMES = ("world", "robot")
"""Observation frames: ``"world"`` (the brief's: world-frame goal direction, world-aligned map)
or ``"robot"`` (goal direction relative to the heading, map rotated with the robot)."""


def wheel_speeds(v: float, omega: float) -> tuple[float, float]:
    """Left and right wheel rim speeds (m/s) realising body speed ``v`` and turn rate ``omega``.

    >>> wheel_speeds(1.0, 1.5)
    (0.7, 1.3)
    """
    half = 0.5 * WHEEL_BASE * omega
    return (round(v - half, 12), round(v + half, 12))


class Modes(enum.Enum):
    """Observation modes of :class:`RobotNavEnv` (``mode=`` accepts a member or its name)."""

    PoseOnly = "PoseOnly"
    """3 floats: goal direction in the world frame (2) and heading / pi (1)."""
    PoseAndLocalMapInline = "PoseAndLocalMapInline"
    """The 3 pose floats followed by the flattened ``map_size x map_size`` local map."""
    PoseAndLocalMap2D = "PoseAndLocalMap2D"
    """A Dict: ``"pose"`` (3 floats) and ``"local_map"`` (``map_size x map_size`` array)."""


def validate_actions(actions) -> tuple[tuple[float, float], ...]:
    """``actions=`` as a tuple of float ``(v, omega)`` pairs: None (the default set), a set's
    name or a list of pairs the wheels can drive; else a ValueError naming the bad entry."""
    if actions is None:
        return DEFAULT_ACTIONS
    if isinstance(actions, str) and actions in ACTION_SETS:
        return ACTION_SETS[actions]
    expected = (
        f"one of the named sets {sorted(ACTION_SETS)} or a non-empty list of (v, omega) pairs "
        "of finite numbers"
    )
    if isinstance(actions, str | bytes | dict):
        raise ValueError(f"actions must be {expected}, got {actions!r}")
    try:
        items = list(actions)
    except TypeError:
        raise ValueError(f"actions must be {expected}, got {actions!r}") from None
    if not items:
        raise ValueError(f"actions must be {expected}, got an empty {type(actions).__name__}")
    out = []
    for i, act in enumerate(items):
        if isinstance(act, str | bytes) or not hasattr(act, "__len__") or len(act) != 2:
            raise ValueError(f"actions[{i}] must be a (v, omega) pair, got {act!r}")
        pair = []
        for val in act:
            if isinstance(val, bool) or not isinstance(val, numbers.Real):
                raise ValueError(f"actions[{i}] = {act!r}: {val!r} is not a real number")
            if not math.isfinite(float(val)):
                raise ValueError(f"actions[{i}] = {act!r}: {val!r} is not finite")
            pair.append(float(val))
        left, right = wheel_speeds(*pair)
        if max(abs(left), abs(right)) > MAX_WHEEL_SPEED + 1e-9:
            raise ValueError(
                f"actions[{i}] = {act!r} needs wheel speeds ({left:g}, {right:g}) m/s, beyond "
                f"MAX_WHEEL_SPEED = {MAX_WHEEL_SPEED} m/s (|v| + |omega| * {WHEEL_BASE / 2:g} "
                f"must be <= {MAX_WHEEL_SPEED})"
            )
        out.append((pair[0], pair[1]))
    return tuple(out)


def check_bool(value, name: str) -> bool:
    """``value`` if it is a bool (numpy bools too), else a ValueError naming it."""
    if isinstance(value, bool | np.bool_):
        return bool(value)
    kind = type(value).__name__
    raise ValueError(f"{name} must be a bool (True or False), got {value!r} ({kind})")


def check_int(value, name: str, allowed: str, low: int = 1, odd: bool = False) -> int:
    """``value`` if it is an integer (not a bool, not a float) ``>= low`` (and odd if asked)."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be {allowed}, got {value!r} ({type(value).__name__})")
    if value < low or (odd and value % 2 == 0):
        raise ValueError(f"{name} must be {allowed}, got {value!r}")
    return int(value)


def check_real(value, name: str, low: float | None = None) -> float:
    """``value`` as a float if it is a finite real number (not a bool) ``>= low``."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a finite number, got {value!r} ({type(value).__name__})")
    out = float(value)
    if not math.isfinite(out) or (low is not None and out < low):
        what = "a finite number" if low is None else f"a finite number >= {low:g}"
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return out


def check_positive(value, what: str) -> float:
    """``value`` as a float if it is a finite real number (not a bool) ``> 0``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{what} must be a positive number, got {value!r}")
    out = float(value)
    if not math.isfinite(out) or out <= 0:
        raise ValueError(f"{what} must be a positive number, got {value!r}")
    return out


def check_point(scenario: Scenario, value, n: int, what: str) -> tuple[float, ...]:
    """``value`` as ``n`` floats, ``(x, y, theta)`` or ``(x, y)``, of a point inside
    ``scenario``'s world with ``ROBOT_RADIUS + CLEARANCE_MARGIN`` to every wall and obstacle."""
    form = "(x, y, theta)" if n == 3 else "(x, y)"
    if isinstance(value, str | bytes) or not hasattr(value, "__len__") or len(value) != n:
        raise ValueError(f"{what} must be {form}, got {value!r}")
    vals = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
            raise ValueError(f"{what} must be {form} of finite numbers, got {value!r}")
        vals.append(float(v))
    x, y = vals[0], vals[1]
    w, h = scenario.width, scenario.height
    if not (0.0 < x < w and 0.0 < y < h):
        raise ValueError(f"{what} {value!r} is outside the world [0, {w:g}] x [0, {h:g}]")
    need = ROBOT_RADIUS + CLEARANCE_MARGIN
    clr = float(clearance(scenario, x, y))
    if clr < need:
        raise ValueError(
            f"{what} {value!r} is inside or too close to an obstacle or wall: clearance "
            f"{clr:.3f} m < {need:g} m (ROBOT_RADIUS + CLEARANCE_MARGIN)"
        )
    return tuple(vals)


def as_mode(mode) -> Modes:
    """``mode`` as a :class:`Modes` member (a member or its name)."""
    if isinstance(mode, Modes):
        return mode
    if isinstance(mode, str):
        for m in Modes:
            if mode == m.name:
                return m
    raise ValueError(f"unknown mode {mode!r}; valid modes: {[m.name for m in Modes]}")


def wrap_angle(theta: float) -> float:
    """Wrap an angle to ``[-pi, pi)``."""
    return (theta + math.pi) % (2.0 * math.pi) - math.pi
