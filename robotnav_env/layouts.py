"""Generated worlds for ``scenario="random"``: seeded obstacle layouts like the brief's world.

A *layout seed* (an int >= 0) fixes one 10 m x 10 m world: :func:`generate_layout` returns the
same :class:`~robotnav_env.scenarios.Scenario` for the same seed, on every machine. A layout
has, like the brief's ``"obstacles"`` world (one 2 m block, two 3 m x 0.6 m bars, circles of
radius 0.5 and 0.6 m):

- 0-2 *blocks*: boxes with sides uniform in [1.0, 2.2] m;
- 1-3 *bars*: boxes [2.0, 3.5] m long and [0.4, 0.8] m thick, horizontal or vertical;
- 1-3 *circles* of radius uniform in [0.4, 0.8] m;

(each count uniform), placed uniformly inside the world (an obstacle that finds no place in 30
tries is left out). Every passage is at least :data:`MIN_PASSAGE` = 0.8 m wide (the robot's 0.5
m diameter plus 0.15 m each side): the gap between two obstacles, or between an obstacle and a
wall, is either 0 (they touch or overlap, so no passage) or at least 0.8 m. An obstacle drawn
closer than that to a wall is moved onto the wall; one drawn closer than that to another
obstacle, without touching it, is redrawn. Obstacles that touch walls or each other make dead
ends and closed pockets; start/goal pairs are only drawn in one connected free region
(:mod:`robotnav_env.winnable`). The brief's default start ``(1.5, 1.5, pi/4)`` and goal ``(8.5,
8.5)`` stay at least :data:`KEEP_CLEAR` from every obstacle and form a winnable pair (checked
with the brief's three actions, so with the ``"rotate"`` and ``"creep"`` sets too), so
``random_start_goal=False`` works on every layout.

That is the default ``gaps="wide"`` style. ``gaps="narrow"`` (:data:`GAP_STYLES`) is closer to
the brief's world, which has a 0.5 m slit between its circle and its central box and a 0.7 m
passage: gaps of up to the robot's 0.5 m diameter (closed: the robot cannot pass) are kept, and
passages must be at least 0.7 m wide.

Seed ranges (disjoint, so a test world is never a training world):

- training: :data:`TRAIN_LAYOUTS` = ``range(0, 1_000_000)``, drawn uniformly;
- validation: :data:`VALIDATION_LAYOUTS`, the 10 seeds ``1_000_000 .. 1_000_009``;
- test: :data:`TEST_LAYOUTS`, the 20 seeds ``2_000_000 .. 2_000_019``.

>>> sc = generate_layout(7)
>>> sc.name, sc.width, len(sc.obstacles)
('random-7', 10.0, 5)
>>> generate_layout(7) == sc, generate_layout(8) == sc
(True, False)
"""

from __future__ import annotations

import functools
import math
import numbers

import numpy as np

from .params import DEFAULT_ACTIONS, GOAL_RADIUS, ROBOT_RADIUS, check_int
from .scenarios import Box, Circle, Obstacle, Scenario
from .winnable import point_clearance_to, winnable

__all__ = [
    "GAP_STYLES",
    "KEEP_CLEAR",
    "LAYOUT_SETS",
    "MIN_PASSAGE",
    "TEST_LAYOUTS",
    "TRAIN_LAYOUTS",
    "VALIDATION_LAYOUTS",
    "LayoutSchedule",
    "generate_layout",
    "obstacle_gap",
    "wall_gaps",
]

MIN_PASSAGE = 0.8
"""m, the narrowest passage of a generated layout (robot diameter 0.5 m + 0.15 m each side)."""
KEEP_CLEAR = 1.0
"""m, gap kept between every obstacle and the brief's default start and goal points."""
TRAIN_LAYOUTS = range(0, 1_000_000)
"""Layout seeds that training draws from (uniformly)."""
VALIDATION_LAYOUTS = tuple(range(1_000_000, 1_000_010))
"""The 10 fixed validation layouts (choosing the best policy during training)."""
TEST_LAYOUTS = tuple(range(2_000_000, 2_000_020))
"""The 20 fixed held-out test layouts (never used for training or choosing)."""
GAP_STYLES = {"wide": (MIN_PASSAGE, 0.0), "narrow": (0.7, 2 * ROBOT_RADIUS)}
"""``layout_gaps=`` styles: (narrowest passage, widest closed slit) in metres."""
LAYOUT_SETS = {"train": TRAIN_LAYOUTS, "validation": VALIDATION_LAYOUTS, "test": TEST_LAYOUTS}
"""Named layout sets accepted by ``layouts=``."""

_START = (1.5, 1.5, math.pi / 4)
_GOAL = (8.5, 8.5)
_TOUCH = 1e-9  # m, a gap this small is rounding: the two touch
_STREAM = 0x6C61796F  # a tag mixed into every layout's seed: its own random stream


def obstacle_gap(a: Obstacle, b: Obstacle) -> float:
    """Distance (m) between two obstacles, 0 when they touch or overlap.

    >>> obstacle_gap(Box(0.0, 0.0, 2.0, 2.0), Circle(3.0, 0.0, 1.0))
    1.0
    """
    if isinstance(a, Circle) and isinstance(b, Circle):
        return max(math.hypot(a.cx - b.cx, a.cy - b.cy) - a.radius - b.radius, 0.0)
    if isinstance(a, Circle):
        a, b = b, a
    if isinstance(b, Circle):
        return max(point_clearance_to(a, b.cx, b.cy) - b.radius, 0.0)
    dx = max(abs(a.cx - b.cx) - 0.5 * (a.width + b.width), 0.0)
    dy = max(abs(a.cy - b.cy) - 0.5 * (a.height + b.height), 0.0)
    return math.hypot(dx, dy)


def wall_gaps(o: Obstacle, width: float, height: float) -> tuple[float, float, float, float]:
    """Gaps (m) from an obstacle inside the world to the left, bottom, right and top walls."""
    x0, y0, x1, y1 = o.bounds
    return (x0, y0, width - x1, height - y1)


def _draw(kind: str, rng: np.random.Generator, w: float, h: float) -> Obstacle:
    """One obstacle of ``kind`` at a uniform position inside the world."""
    if kind == "circle":
        r = float(rng.uniform(0.4, 0.8))
        return Circle(float(rng.uniform(r, w - r)), float(rng.uniform(r, h - r)), r)
    if kind == "block":
        bw, bh = (float(v) for v in rng.uniform(1.0, 2.2, size=2))
    else:
        long, thin = float(rng.uniform(2.0, 3.5)), float(rng.uniform(0.4, 0.8))
        bw, bh = (long, thin) if rng.random() < 0.5 else (thin, long)
    return Box(
        float(rng.uniform(bw / 2, w - bw / 2)), float(rng.uniform(bh / 2, h - bh / 2)), bw, bh
    )


def _snap(o: Obstacle, w: float, h: float, passage: float, slit: float) -> Obstacle:
    """``o`` moved onto each wall it is closer to than ``passage`` (but more than ``slit``)."""
    left, bottom, right, top = wall_gaps(o, w, h)
    hw, hh = (o.radius, o.radius) if isinstance(o, Circle) else (o.width / 2, o.height / 2)
    cx = hw if slit < left < passage else (w - hw if slit < right < passage else o.cx)
    cy = hh if slit < bottom < passage else (h - hh if slit < top < passage else o.cy)
    if isinstance(o, Circle):
        return Circle(cx, cy, o.radius)
    return Box(cx, cy, o.width, o.height)


def _fits(o: Obstacle, placed: list[Obstacle], w: float, h: float, passage: float, slit: float
          ) -> bool:  # fmt: skip
    """True if every gap of ``o`` is a closed slit (``<= slit``, or touching) or a passage
    (``>= passage``), and ``o`` keeps the default start and goal clear."""
    closed = max(slit, _TOUCH)
    if any(closed < g < passage for g in wall_gaps(o, w, h)):
        return False
    if any(closed < obstacle_gap(o, p) < passage for p in placed):
        return False
    return all(point_clearance_to(o, *pt[:2]) >= KEEP_CLEAR for pt in (_START, _GOAL))


@functools.lru_cache(maxsize=256)
def generate_layout(
    seed: int, width: float = 10.0, height: float = 10.0, gaps: str = "wide"
) -> Scenario:
    """The world of layout ``seed`` (see the module docstring); the same seed, the same world.

    ``gaps`` (:data:`GAP_STYLES`): ``"wide"``, every gap closed (touching) or a passage of at
    least :data:`MIN_PASSAGE`; ``"narrow"``, like the brief's world, also slits of up to the
    robot's diameter (0.5 m, which it cannot pass) and passages from 0.7 m (the brief's
    narrowest, 0.1 m to spare each side). Each obstacle gets up to 30 placements that keep this
    rule; a layout whose default start/goal pair is not winnable is drawn again (from the same
    seed's stream, so the result stays a function of the seed).
    """
    seed = check_int(seed, "layout_seed", "an int >= 0", low=0)
    if gaps not in GAP_STYLES:
        raise ValueError(f"layout_gaps must be one of {list(GAP_STYLES)}, got {gaps!r}")
    min_passage, slit = GAP_STYLES[gaps]
    rng = np.random.default_rng([_STREAM, seed])
    for _ in range(100):
        counts = rng.integers(0, 3), rng.integers(1, 4), rng.integers(1, 4)
        kinds = ["block"] * counts[0] + ["bar"] * counts[1] + ["circle"] * counts[2]
        placed: list[Obstacle] = []
        for kind in kinds:
            for _ in range(30):
                o = _snap(_draw(kind, rng, width, height), width, height, min_passage, slit)
                if _fits(o, placed, width, height, min_passage, slit):
                    placed.append(o)
                    break
        name = f"random-{seed}" if gaps == "wide" else f"random-{gaps}-{seed}"
        sc = Scenario(name, width, height, tuple(placed), _START, _GOAL)
        if winnable(sc, _START, _GOAL, DEFAULT_ACTIONS, GOAL_RADIUS)[0]:
            return sc
    raise RuntimeError(f"layout seed {seed}: no winnable layout in 100 draws")


def _check_set(layouts) -> tuple[str, range | tuple[int, ...]]:
    """``layouts=`` as ``(name, seeds)``: a named set or a non-empty list of seeds >= 0."""
    if isinstance(layouts, str):
        if layouts not in LAYOUT_SETS:
            names = list(LAYOUT_SETS)
            raise ValueError(f"layouts must be one of {names} or a list of seeds, got {layouts!r}")
        return layouts, LAYOUT_SETS[layouts]
    try:
        seeds = tuple(layouts)
    except TypeError:
        seeds = ()
    if not seeds or not all(
        isinstance(s, numbers.Integral) and not isinstance(s, bool) and s >= 0 for s in seeds
    ):
        raise ValueError(
            f"layouts must be one of {list(LAYOUT_SETS)} or a non-empty list of layout seeds "
            f"(ints >= 0), got {layouts!r}"
        )
    return "custom", tuple(int(s) for s in seeds)


class LayoutSchedule:
    """Which layout each reset of a ``scenario="random"`` env uses.

    ``layout_seed`` fixes one layout for every episode. Otherwise the first reset and then
    every ``layout_every``-th reset draw a new layout uniformly from ``layouts`` (a named set
    of :data:`LAYOUT_SETS` or a list of seeds) with the env's ``np_random``, so seeded resets
    give the same layouts. ``pick(rng, forced)`` returns the layout of the next episode;
    ``forced`` (``reset(options={"layout_seed": s})``) is used for that episode only.

    >>> s = LayoutSchedule("validation", layout_every=2)
    >>> rng = np.random.default_rng(0)
    >>> a, b, c = s.pick(rng), s.pick(rng), s.pick(rng, forced=5)
    >>> a == b and a in VALIDATION_LAYOUTS, c
    (True, 5)
    """

    def __init__(self, layouts="train", layout_seed=None, layout_every=1):
        self.name, self.seeds = _check_set(layouts)
        if layout_seed is not None:
            layout_seed = check_int(layout_seed, "layout_seed", "None or an int >= 0", low=0)
        self.layout_seed = layout_seed
        self.every = check_int(layout_every, "layout_every", "an int >= 1")
        self.current = self.seeds[0] if layout_seed is None else layout_seed
        self.uses = 0

    def pick(self, rng: np.random.Generator, forced=None) -> int:
        """The layout seed of the next episode (see the class docstring)."""
        if forced is not None:
            return check_int(forced, "options['layout_seed']", "an int >= 0", low=0)
        if self.layout_seed is not None:
            return self.layout_seed
        if self.uses % self.every == 0:
            self.current = int(self.seeds[int(rng.integers(len(self.seeds)))])
        self.uses += 1
        return self.current
