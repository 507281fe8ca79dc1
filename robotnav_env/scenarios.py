"""Static worlds for :class:`robotnav_env.RobotNavEnv`: obstacles and scenarios.

A world is the rectangle ``[0, width] x [0, height]`` (metres, ``+x`` to the right, ``+y`` up,
angles counter-clockwise from ``+x``), closed by border walls, with axis-aligned boxes and
circles as static obstacles. A :class:`Scenario` bundles a world with a default start pose
and goal.

>>> list_scenarios()
['empty', 'obstacles']
>>> sc = get_scenario("obstacles")
>>> sc.width, sc.height, len(sc.obstacles)
(10.0, 10.0, 5)
>>> round(float(clearance(sc, 1.5, 1.5)), 3)  # distance to the nearest wall or obstacle
1.5
>>> as_obstacle(("circle", 2.0, 3.0, 0.5))
Circle(cx=2.0, cy=3.0, radius=0.5)
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Box",
    "Circle",
    "Obstacle",
    "Scenario",
    "SCENARIOS",
    "as_obstacle",
    "clearance",
    "get_scenario",
    "list_scenarios",
]


def _real(value, what: str) -> float:
    """Return ``value`` as a finite float or raise a ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{what} must be a real number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ValueError(f"{what} must be finite, got {value!r}")
    return out


@dataclass(frozen=True)
class Box:
    """Axis-aligned box obstacle: centre ``(cx, cy)`` and full ``width`` x ``height`` (m)."""

    cx: float
    cy: float
    width: float
    height: float

    def __post_init__(self):
        for name in ("cx", "cy", "width", "height"):
            object.__setattr__(self, name, _real(getattr(self, name), f"Box.{name}"))
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"Box width and height must be > 0, got {self!r}")

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` in metres."""
        hw, hh = 0.5 * self.width, 0.5 * self.height
        return (self.cx - hw, self.cy - hh, self.cx + hw, self.cy + hh)

    def distance(self, x, y):
        """Euclidean distance from point(s) ``(x, y)`` to the box (0 inside). Vectorised."""
        dx = np.maximum(np.abs(np.asarray(x, dtype=float) - self.cx) - 0.5 * self.width, 0.0)
        dy = np.maximum(np.abs(np.asarray(y, dtype=float) - self.cy) - 0.5 * self.height, 0.0)
        return np.hypot(dx, dy)


@dataclass(frozen=True)
class Circle:
    """Circular obstacle: centre ``(cx, cy)`` and ``radius`` (m)."""

    cx: float
    cy: float
    radius: float

    def __post_init__(self):
        for name in ("cx", "cy", "radius"):
            object.__setattr__(self, name, _real(getattr(self, name), f"Circle.{name}"))
        if self.radius <= 0:
            raise ValueError(f"Circle radius must be > 0, got {self!r}")

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` in metres."""
        r = self.radius
        return (self.cx - r, self.cy - r, self.cx + r, self.cy + r)

    def distance(self, x, y):
        """Euclidean distance from point(s) ``(x, y)`` to the disc (0 inside). Vectorised."""
        d = np.hypot(np.asarray(x, dtype=float) - self.cx, np.asarray(y, dtype=float) - self.cy)
        return np.maximum(d - self.radius, 0.0)


Obstacle = Box | Circle


def as_obstacle(spec) -> Obstacle:
    """Turn an obstacle spec into a :class:`Box` or :class:`Circle`.

    Accepted specs: a ``Box``/``Circle`` instance, a tuple ``("box", cx, cy, width, height)``
    or ``("circle", cx, cy, radius)``, or a dict ``{"type": "box", "cx": .., "cy": ..,
    "width": .., "height": ..}`` / ``{"type": "circle", "cx": .., "cy": .., "radius": ..}``.
    """
    if isinstance(spec, Box | Circle):
        return spec
    kinds = {"box": Box, "circle": Circle}
    try:
        if isinstance(spec, dict):
            kw = dict(spec)
            kind = str(kw.pop("type")).lower()
            return kinds[kind](**kw)
        if isinstance(spec, Sequence) and not isinstance(spec, str) and len(spec) > 0:
            kind = str(spec[0]).lower()
            return kinds[kind](*spec[1:])
    except (KeyError, TypeError) as exc:
        raise ValueError(
            f"invalid obstacle spec {spec!r}: expected Box/Circle, ('box', cx, cy, w, h), "
            f"('circle', cx, cy, r) or a dict with a 'type' key ({exc})"
        ) from None
    raise ValueError(
        f"invalid obstacle spec {spec!r}: expected Box/Circle, ('box', cx, cy, w, h) "
        "or ('circle', cx, cy, r)"
    )


@dataclass(frozen=True)
class Scenario:
    """A world (size, obstacles) with a default start pose and goal.

    ``start`` is ``(x, y, theta)`` in metres/radians, ``goal`` is ``(x, y)`` in metres.
    """

    name: str
    width: float
    height: float
    obstacles: tuple[Obstacle, ...] = field(default_factory=tuple)
    start: tuple[float, float, float] = (1.5, 1.5, math.pi / 4)
    goal: tuple[float, float] = (8.5, 8.5)

    def __post_init__(self):
        w = _real(self.width, "Scenario.width")
        h = _real(self.height, "Scenario.height")
        if w <= 0 or h <= 0:
            raise ValueError(
                f"Scenario width/height must be > 0, got {self.width!r}, {self.height!r}"
            )
        object.__setattr__(self, "width", w)
        object.__setattr__(self, "height", h)
        object.__setattr__(self, "obstacles", tuple(as_obstacle(o) for o in self.obstacles))
        object.__setattr__(self, "start", tuple(float(v) for v in self.start))
        object.__setattr__(self, "goal", tuple(float(v) for v in self.goal))

    def with_obstacles(self, obstacles) -> Scenario:
        """Copy of this scenario with its obstacle list replaced by ``obstacles``."""
        if isinstance(obstacles, str | bytes) or not hasattr(obstacles, "__iter__"):
            raise ValueError(
                f"obstacles={obstacles!r} must be a list of obstacle specs: Box/Circle, "
                "('box', cx, cy, w, h), ('circle', cx, cy, r) or a dict with a 'type' key"
            )
        return Scenario(
            name=self.name,
            width=self.width,
            height=self.height,
            obstacles=tuple(as_obstacle(o) for o in obstacles),
            start=self.start,
            goal=self.goal,
        )


def clearance(scenario: Scenario, x, y):
    """Distance (m) from point(s) ``(x, y)`` to the nearest wall or obstacle. Vectorised.

    Zero inside an obstacle; negative outside the world (minus the distance to the border).
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    d = np.minimum(np.minimum(x, scenario.width - x), np.minimum(y, scenario.height - y))
    for obs in scenario.obstacles:
        d = np.minimum(d, obs.distance(x, y))
    return d


SCENARIOS: dict[str, Scenario] = {
    "empty": Scenario(name="empty", width=10.0, height=10.0),
    "obstacles": Scenario(
        name="obstacles",
        width=10.0,
        height=10.0,
        obstacles=(
            Box(5.0, 5.0, 2.0, 2.0),  # blocks the straight diagonal from start to goal
            Box(2.5, 7.0, 3.0, 0.6),
            Box(7.5, 3.0, 0.6, 3.0),
            Circle(3.0, 4.0, 0.5),
            Circle(7.5, 7.0, 0.6),
        ),
    ),
}
"""Built-in scenarios (10 m x 10 m). Both start at ``(1.5, 1.5, pi/4)`` with goal ``(8.5, 8.5)``."""


def list_scenarios() -> list[str]:
    """Names of the built-in scenarios."""
    return list(SCENARIOS)


def get_scenario(name) -> Scenario:
    """Return the built-in scenario ``name`` (or ``name`` itself if it is a :class:`Scenario`).

    >>> get_scenario("nope")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: unknown scenario 'nope'; valid scenarios: ['empty', 'obstacles'] (and, in the ...
    """
    if isinstance(name, Scenario):
        return name
    if isinstance(name, str) and name in SCENARIOS:
        return SCENARIOS[name]
    raise ValueError(
        f"unknown scenario {name!r}; valid scenarios: {list_scenarios()} (and, in the env, "
        "'random': generated layouts)"
    )
