"""Is a start/goal pair winnable? Cheap sufficient conditions used when sampling and on reset.

A pair is *winnable* when some sequence of the env's actions reaches the goal without a
collision. The env checks two things, both cheap enough for every reset:

1. **the start survives**: with a turn-in-place action (``v == 0``, ``omega != 0``) every start
   with clearance survives (rotating on the spot never moves the disc). Otherwise, with
   forward-only arcs (the brief's three actions), the robot must be able to drive straight for
   ``k`` steps (``k`` in :data:`STRAIGHT_STEPS`) and then circle forever on one of its turning
   arcs: the circle of centres (radius ``|v / omega|``) swept by the robot disc must stay
   ``margin`` clear of every wall and obstacle. A start that is already on a straight,
   collision-free line into the goal disc also counts.
2. **the goal is connected to the start**: both lie in the same connected component of the
   free space shrunk by the robot radius (a flood fill on a 5 cm grid, cached per scenario).

With a turn-in-place action and a translation, (1) and (2) make the pair winnable: turn on the
spot and follow a polyline through the free space. With forward-only arcs, (1) and (2) are
sufficient in the empty world (from a free circle the tangent towards the goal stays inside the
convex world); among obstacles the tests check them against an independent search that drives
the real env to the goal.

>>> from robotnav_env.scenarios import get_scenario
>>> sc = get_scenario("empty")
>>> from robotnav_env.params import DEFAULT_ACTIONS, ROTATE_ACTIONS
>>> winnable(sc, (0.35, 5.0, 3.1416), (8.0, 5.0), DEFAULT_ACTIONS, 0.4)[0]  # faces the wall
False
>>> winnable(sc, (0.35, 5.0, 3.1416), (8.0, 5.0), ROTATE_ACTIONS, 0.4)[0]  # can turn on the spot
True
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .params import CLEARANCE_MARGIN, DT, ROBOT_RADIUS
from .scenarios import Scenario, clearance

__all__ = [
    "STRAIGHT_STEPS",
    "WIN_MARGIN",
    "can_rotate",
    "component_labels",
    "label_runs",
    "point_clearance",
    "point_clearance_to",
    "sample_point",
    "sample_start_goal",
    "start_survives",
    "same_component",
    "winnable",
]

WIN_MARGIN = 0.02
"""m, extra gap kept between the robot disc and obstacles in the survival check."""
STRAIGHT_STEPS = (0, 2, 4, 6, 8, 10, 15, 20)
"""Straight steps tried before circling (the robot may first have to leave a corner)."""
_GRID = 0.05  # m, cell of the free-space flood fill


def point_clearance(scenario: Scenario, x: float, y: float) -> float:
    """Scalar :func:`robotnav_env.scenarios.clearance` in plain Python (fast for one point)."""
    d = min(x, scenario.width - x, y, scenario.height - y)
    for o in scenario.obstacles:
        if hasattr(o, "radius"):
            e = max(math.hypot(x - o.cx, y - o.cy) - o.radius, 0.0)
        else:
            ex = abs(x - o.cx) - 0.5 * o.width
            ey = abs(y - o.cy) - 0.5 * o.height
            e = math.hypot(max(ex, 0.0), max(ey, 0.0))
        if e < d:
            d = e
    return d


def point_clearance_to(obstacle, x: float, y: float) -> float:
    """Distance (m) from the point ``(x, y)`` to one obstacle (0 inside), plain Python."""
    if hasattr(obstacle, "radius"):
        return max(math.hypot(x - obstacle.cx, y - obstacle.cy) - obstacle.radius, 0.0)
    ex = abs(x - obstacle.cx) - 0.5 * obstacle.width
    ey = abs(y - obstacle.cy) - 0.5 * obstacle.height
    return math.hypot(max(ex, 0.0), max(ey, 0.0))


def can_rotate(actions) -> bool:
    """True if some action turns on the spot and some action translates."""
    rot = any(v == 0.0 and w != 0.0 for v, w in actions)
    return rot and any(v != 0.0 for v, _ in actions)


def _segment_clear(scenario, x, y, th, length, need) -> bool:
    """True if every point of the segment keeps clearance >= ``need`` (sampled at least every
    4 cm, and further apart where the clearance itself proves the gap free)."""
    c, s = math.cos(th), math.sin(th)
    total = abs(length)
    sign = 1.0 if length >= 0 else -1.0
    t = 0.0
    while True:
        t = min(t, total)
        clr = point_clearance(scenario, x + sign * t * c, y + sign * t * s)
        if clr < need:
            return False
        if t >= total:
            return True
        t += max(clr - need, 0.04)


def start_survives(scenario: Scenario, start, actions, margin: float = WIN_MARGIN) -> bool:
    """True if some action sequence from ``start`` never collides (see the module docstring)."""
    if can_rotate(actions):
        return True
    x, y, th = start
    need = ROBOT_RADIUS + margin
    turns = [v / w for v, w in actions if v != 0.0 and w != 0.0]  # signed radii
    if not turns:
        return False
    c, s = math.cos(th), math.sin(th)

    def circles_fit(px: float, py: float) -> bool:
        return any(
            point_clearance(scenario, px - r * s, py + r * c) >= abs(r) + need for r in turns
        )

    if circles_fit(x, y):
        return True
    for v in [v for v, w in actions if w == 0.0 and v != 0.0]:
        done = 0.0
        for k in STRAIGHT_STEPS[1:]:
            dist = v * k * DT
            px, py = x + done * c, y + done * s
            if not _segment_clear(scenario, px, py, th, dist - done, need):
                break  # blocked: longer straight runs are blocked too
            done = dist
            if circles_fit(x + dist * c, y + dist * s):
                return True
    return False


def _direct_shot(scenario, start, goal, goal_radius, actions, margin) -> bool:
    """True if driving straight ahead enters the goal disc before any collision."""
    x, y, th = start
    need = ROBOT_RADIUS + margin
    c, s = math.cos(th), math.sin(th)
    gx, gy = goal[0] - x, goal[1] - y
    for v in [v for v, w in actions if w == 0.0 and v != 0.0]:
        sign = 1.0 if v > 0 else -1.0
        along = sign * (gx * c + gy * s)  # goal coordinate along the direction of travel
        across = abs(gy * c - gx * s)
        inner = goal_radius - 0.01
        if along <= 0.0 or across >= inner:
            continue
        # first step end inside the disc, if the straight run gets there without contact
        step = abs(v) * DT
        k = math.ceil(max(along - math.sqrt(inner**2 - across**2), step) / step)
        if math.hypot(along - k * step, across) < inner and _segment_clear(
            scenario, x, y, th, sign * k * step, need
        ):
            return True
    return False


@functools.lru_cache(maxsize=64)
def component_labels(scenario: Scenario, margin: float = WIN_MARGIN) -> np.ndarray:
    """Connected components (4-neighbour) of the free cells of a 5 cm grid.

    A cell is free when its centre has clearance ``>= ROBOT_RADIUS + margin``. Returns an int32
    ``(ny, nx)`` array: -1 for blocked cells, else the component label, numbered in the raster
    order of each component's first cell. Row ``i`` is centred at ``y = (i + 0.5) * 0.05``,
    column ``j`` at ``x = (j + 0.5) * 0.05``. The free cells of each row form runs; runs of
    neighbouring rows that share a column are joined (union-find), a few ms per world.
    """
    nx = int(math.ceil(scenario.width / _GRID))
    ny = int(math.ceil(scenario.height / _GRID))
    xs = (np.arange(nx) + 0.5) * _GRID
    ys = (np.arange(ny) + 0.5) * _GRID
    gx, gy = np.meshgrid(xs, ys)
    free = clearance(scenario, gx, gy) >= ROBOT_RADIUS + margin
    return label_runs(free)


def label_runs(free: np.ndarray) -> np.ndarray:
    """4-neighbour component labels of a boolean grid (-1 where False), numbered in the raster
    order of each component's first cell."""
    ny, nx = free.shape
    parent: list[int] = []

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    edges = np.diff(np.pad(free, ((0, 0), (1, 1))).astype(np.int8), axis=1)
    runs: list[tuple[int, int, int, int]] = []  # (row, first column, end column, run id)
    prev: list[tuple[int, int, int, int]] = []
    for i in range(ny):
        cur = []
        p = 0
        ends = np.flatnonzero(edges[i] == -1).tolist()
        for j0, j1 in zip(np.flatnonzero(edges[i] == 1).tolist(), ends, strict=True):
            rid = len(parent)
            parent.append(rid)
            while p < len(prev) and prev[p][2] <= j0:
                p += 1  # ends left of this run: no later run of this row touches it either
            q = p
            while q < len(prev) and prev[q][1] < j1:  # shares a column with this run
                a, b = find(rid), find(prev[q][3])
                if a != b:
                    parent[max(a, b)] = min(a, b)
                q += 1
            cur.append((i, j0, j1, rid))
        runs += cur
        prev = cur
    labels = np.full((ny, nx), -1, dtype=np.int32)
    number: dict[int, int] = {}
    for i, j0, j1, rid in runs:
        labels[i, j0:j1] = number.setdefault(find(rid), len(number))
    return labels


def _label(scenario: Scenario, x: float, y: float) -> int:
    labels = component_labels(scenario)
    ny, nx = labels.shape
    i = min(ny - 1, max(0, int(y / _GRID)))
    j = min(nx - 1, max(0, int(x / _GRID)))
    best = labels[i, j]
    if best >= 0:
        return int(best)
    # the point's own cell can be blocked when it sits right at the margin: nearest free cell
    for a in range(max(0, i - 1), min(ny, i + 2)):
        for b in range(max(0, j - 1), min(nx, j + 2)):
            if labels[a, b] >= 0:
                return int(labels[a, b])
    return -1


def same_component(scenario: Scenario, a, b) -> bool:
    """True if points ``a`` and ``b`` lie in the same free-space component."""
    la = _label(scenario, a[0], a[1])
    return la >= 0 and la == _label(scenario, b[0], b[1])


def winnable(scenario: Scenario, start, goal, actions, goal_radius: float) -> tuple[bool, str]:
    """``(True, "")`` if the pair passes both checks, else ``(False, why)``."""
    if not start_survives(scenario, start, actions) and not _direct_shot(
        scenario, start, goal, goal_radius, actions, WIN_MARGIN
    ):
        return False, (
            "every action sequence from this start collides: no straight run followed by a "
            "full turning circle fits (add a turn-in-place action, e.g. actions='rotate')"
        )
    if not same_component(scenario, start, goal):
        return False, "the goal is not connected to the start through the free space"
    return True, ""


def sample_point(scenario: Scenario, rng: np.random.Generator) -> tuple[float, float] | None:
    """A uniform point with clearance ``>= ROBOT_RADIUS + CLEARANCE_MARGIN`` (None after 64
    misses)."""
    w, h = scenario.width, scenario.height
    need = ROBOT_RADIUS + CLEARANCE_MARGIN
    uniform = rng.uniform
    for _ in range(64):
        x, y = uniform(need, w - need), uniform(need, h - need)
        if point_clearance(scenario, x, y) >= need:
            return (float(x), float(y))
    return None


def sample_start_goal(
    scenario: Scenario,
    rng: np.random.Generator,
    actions,
    far: float,
    start=None,
    goal=None,
    check: bool = True,
):
    """Sample the missing start and/or goal (at least ``far`` apart); with ``check``, only
    winnable pairs. None when 200 tries find none.

    The start position, heading and goal are drawn uniformly (position and goal in the free
    space, heading in ``[-pi, pi)``); a heading from which every action sequence collides is
    redrawn (up to 16 times, then the position too), and so is a goal that is not connected
    to the start.
    """
    fixed_start, fixed_goal = start, goal
    for _ in range(200):
        start, goal = fixed_start, fixed_goal
        if start is None:
            p = sample_point(scenario, rng)
            if p is None:
                continue
            for _ in range(16):
                theta = float(rng.uniform(-math.pi, math.pi))
                if not check or start_survives(scenario, (p[0], p[1], theta), actions):
                    start = (p[0], p[1], theta)
                    break
            if start is None:
                continue
        if goal is None:
            p = sample_point(scenario, rng)
            if p is None or math.hypot(p[0] - start[0], p[1] - start[1]) < far:
                continue
            goal = p
        if check and not same_component(scenario, start, goal):
            continue  # (the start's survival was checked when it was drawn or given)
        return start, goal
    return None
