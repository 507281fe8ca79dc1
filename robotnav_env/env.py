"""RobotNav: a differential-drive robot that drives to a goal among static obstacles (pymunk)."""

from __future__ import annotations

import bisect
import math

import gymnasium as gym
import numpy as np
import pymunk
from gymnasium import spaces

from .layouts import LayoutSchedule, generate_layout
from .params import (
    ACTION_SETS,
    CLEARANCE_MARGIN,
    COLLISION_REWARD,
    CREEP_ACTIONS,
    DEFAULT_ACTIONS,
    DISTANCE_SCALE,
    DT,
    FRAMES,
    GOAL_RADIUS,
    GOAL_REWARD,
    MAX_EPISODE_STEPS,
    MAX_WHEEL_SPEED,
    MIN_START_GOAL_DISTANCE,
    PHYSICS_SUBSTEPS,
    ROBOT_RADIUS,
    ROTATE_ACTIONS,
    WALL_THICKNESS,
    WHEEL_BASE,
    Modes,
    as_mode,
    check_bool,
    check_int,
    check_point,
    check_positive,
    check_real,
    validate_actions,
    wheel_speeds,
    wrap_angle,
)
from .scenarios import Scenario, get_scenario
from .winnable import point_clearance_to, sample_start_goal, start_survives, winnable

__all__ = [
    "ACTION_SETS",
    "CLEARANCE_MARGIN",
    "CREEP_ACTIONS",
    "COLLISION_REWARD",
    "DEFAULT_ACTIONS",
    "DISTANCE_SCALE",
    "DT",
    "GOAL_RADIUS",
    "GOAL_REWARD",
    "MAX_EPISODE_STEPS",
    "MAX_WHEEL_SPEED",
    "MIN_START_GOAL_DISTANCE",
    "Modes",
    "PHYSICS_SUBSTEPS",
    "ROBOT_RADIUS",
    "ROTATE_ACTIONS",
    "RobotNavEnv",
    "WHEEL_BASE",
    "wheel_speeds",
]

_ROBOT_COLLISION_TYPE = 1
_ROBOT_CATEGORY = 0b10
_STATIC_COLLISION_TYPE = 2


class RobotNavEnv(gym.Env):
    r"""Drive a circular differential-drive robot to a goal without hitting anything.

    ## Description

    A circular robot (radius `ROBOT_RADIUS` = 0.25 m, wheel base `WHEEL_BASE` = 0.4 m) lives
    in a 10 m x 10 m world closed by border walls and, in the `"obstacles"` scenario, a few
    static boxes and circles. Physics and collision detection use pymunk. Each `step` lasts
    `DT` = 0.1 s and is integrated in `PHYSICS_SUBSTEPS` = 10 pymunk steps. The chosen action
    is a body speed `v` (m/s, along the heading) and a turn rate `omega` (rad/s); every
    sub-step sets the robot's velocity so that its motion follows the exact unicycle arc
    (velocity `v * sinc(omega*h/2)` along the mid-sub-step heading, angular velocity `omega`).
    Without collisions, driving straight for `T` seconds therefore moves exactly `v*T` along
    the heading, and turning changes the heading by exactly `omega*T`, the position moving
    along the circular arc of radius `v/omega`.

    World frame: `+x` right, `+y` up, angles counter-clockwise from `+x`, in metres/radians.

    ## Action Space

    `Discrete(len(actions))`. Action `i` applies the pair `actions[i] = (v, omega)`. The
    default `DEFAULT_ACTIONS` are:

    - 0: forward, `(1.0, 0.0)`
    - 1: forward while turning left, `(1.0, 1.5)`
    - 2: forward while turning right, `(1.0, -1.5)`

    Named sets: `actions="default"` (the three above), `"rotate"` (plus turning on the spot,
    `(0, +3)` and `(0, -3)`) and `"creep"` (plus slow tight turns `(0.25, +-2.5)`, radius
    0.1 m). Pass `actions=[...]` to use your own list, e.g. a reverse `(-0.5, 0.0)`. Every pair
    must be reachable by the wheels: `|v| + |omega| * WHEEL_BASE / 2 <= MAX_WHEEL_SPEED`.

    ## Observation Space

    With `d = goal - position` (world frame) and heading `theta` wrapped to `[-pi, pi)`:

    | Num | Observation                          | Min  | Max |
    |-----|--------------------------------------|------|-----|
    | 0   | `d_x / ||d||` (goal direction, x)    | -1   | 1   |
    | 1   | `d_y / ||d||` (goal direction, y)    | -1   | 1   |
    | 2   | `theta / pi` (robot heading)         | -1   | 1   |
    | 3.. | local map cells (Inline mode only)   | 0    | 1   |

    - `Modes.PoseOnly`: `Box(-1, 1, (3,), float32)`, entries 0-2.
    - `Modes.PoseAndLocalMapInline`: `Box((3 + map_size**2,), float32)`: entries 0-2 then the
      local map flattened in row-major (C) order.
    - `Modes.PoseAndLocalMap2D`: `Dict(pose=Box(-1, 1, (3,)), local_map=Box(0, 1,
      (map_size, map_size)))`, both float32.

    The distance itself is not observed (only the direction); at zero distance the direction
    is `(0, 0)`. With `frame="robot"` entries 0-1 are the goal direction relative to the
    heading (ahead, left) and the local map is :meth:`local_map_robot` (rotated with the
    robot); the default `frame="world"` is the layout described here.

    The local map is a `map_size x map_size` occupancy grid (1 = occupied, 0 = free) of cells
    of `map_resolution` metres, centred on the robot: the centre cell `(c, c)`, `c =
    map_size // 2`, is centred on the robot position. It is aligned with the world axes (not
    rotated with the robot), because the goal direction in the pose part is also expressed in
    the world frame together with the absolute heading: the agent sees one consistent frame.
    Row 0 is the *top* (`+y`) and column 0 the *left* (`-x`), as in an image of the world:
    cell `[i, j]` covers the square of side `map_resolution` centred at
    `(x + (j - c) * map_resolution, y - (i - c) * map_resolution)`. A cell is occupied when
    its square overlaps an obstacle (positive-area overlap) or extends outside the world
    rectangle, so walls and everything beyond them count as occupied.

    ## Rewards

    - every step: `-distance_scale * ||d|| + progress_scale * (||d_prev|| - ||d||) -
      time_penalty` (defaults 0.01, 0 and 0: the brief's `-0.01 * distance`), `||d||`
      measured after the step;
    - the step in which the robot collides: exactly `collision_reward` (default -100);
    - the step in which the goal is reached (`||d|| < goal_radius`): exactly `goal_reward`
      (default +100).

    The defaults make crashing never pay: the largest possible sum of distance penalties in
    a 500-step episode is `500 * 0.01 * 14.15 m (the world diagonal) = 70.7 < 100`, so even
    wandering until the time limit returns more than any crash, and reaching the goal more.

    ## Starting State

    Each scenario has a default start pose `(x, y, theta)` and goal `(x, y)`; both built-in
    scenarios use start `(1.5, 1.5, pi/4)` and goal `(8.5, 8.5)`. They can be overridden by the
    constructor (`start=`, `goal=`), by `reset(options={"start": (x, y, theta), "goal": (x,
    y)})`, or sampled uniformly from free space with `self.np_random` (`random_start_goal=True`
    or `options={"random": True}`; values given explicitly in `options` are kept), with a start
    heading uniform in `[-pi, pi)` and `||goal - start|| >= min_start_goal_distance`. Start and
    goal must lie in the world with at least `ROBOT_RADIUS + CLEARANCE_MARGIN` (0.3 m) to any
    wall or obstacle, otherwise a ValueError is raised: by the constructor for `start=`/`goal=`
    and, unless `random_start_goal`, the scenario's; else by the reset that uses them. With
    `check_winnable=True` (default) every pair is winnable (:mod:`robotnav_env.winnable`): a
    sampled heading from which every action sequence collides is redrawn, and so is a goal
    outside the start's free-space component; an explicit pair that fails the check raises a
    ValueError unless `options={"allow_unwinnable": True}`. :meth:`teleport` places the robot
    anywhere (for searches).

    ## Generated Worlds

    An environment change beyond the brief: `scenario="random"` draws seeded worlds like the
    `"obstacles"` one (:mod:`robotnav_env.layouts`: 2-8 boxes and circles, every passage at
    least 0.8 m wide, the default start/goal clear and winnable). `layout_seed=s` fixes one
    layout; else one is drawn with `self.np_random` from `layouts` (`"train"`: seeds 0-999999,
    `"validation"`: 10 fixed seeds from 1000000, `"test"`: 20 fixed seeds from 2000000, or a
    list of seeds) on the first reset and then on every `layout_every`-th reset; a reset with
    `options={"layout_seed": s}` uses layout `s` for that episode. `info["layout_seed"]` names
    the episode's layout.

    ## Episode End

    1. Termination: the robot touches a wall or an obstacle (detected by pymunk, the robot
       stops at the contact point; stepping on without `reset` keeps it stuck there and
       repeats the collision).
    2. Termination: the robot centre is within `goal_radius` of the goal (`info["is_success"]`).
    3. Truncation: the registered `"RobotNav-v0"` is wrapped in a `TimeLimit` of
       `MAX_EPISODE_STEPS` = 500 steps; the env itself never truncates.

    `info` holds `distance` (m), `is_success`, `collision`, `pose` `(x, y, theta)` and `goal`.

    ## Arguments

    ```python
    import gymnasium as gym
    import robotnav_env
    env = gym.make("RobotNav-v0", mode="PoseAndLocalMapInline", scenario="obstacles")
    ```

    - `mode` (`Modes` or its name, default `Modes.PoseOnly`): observation layout.
    - `scenario` (`"empty"`, `"obstacles"`, `"random"` or a `Scenario`; default `"empty"`).
    - `obstacles` (list, default `None`): replaces the scenario's obstacles (`Box`,
      `Circle`, `("box", cx, cy, w, h)` or `("circle", cx, cy, r)`).
    - `actions` (list of `(v, omega)`, default `DEFAULT_ACTIONS`).
    - `start`, `goal` (default `None` = the scenario's): default start pose / goal.
    - `random_start_goal` (bool, default `False`): sample start and goal at every reset.
    - `min_start_goal_distance` (m, default 3.0), `goal_radius` (m, default 0.4).
    - `distance_scale` (default 0.01), `collision_reward` (default -100.0),
      `goal_reward` (default 100.0), `progress_scale` (default 0), `time_penalty` (default 0).
    - `check_winnable` (bool, default `True`), `frame` (`"world"` or `"robot"`).
    - `map_size` (odd int, default 11), `map_resolution` (m per cell, default 0.25).
    - `render_mode` (`None` or `"rgb_array"`), `render_size` (pixels of the longer image side,
      default 480), `render_local_map` (bool, default `False`: shade the local-map window).
    - `layouts` (default `"train"`), `layout_seed` (default `None`), `layout_every` (default
      1), `layout_gaps` (`"wide"`, default, or `"narrow"`: slits and 0.7 m passages as in the
      brief's world): the generated worlds of `scenario="random"` (above).

    Besides `render()`, `render_background()`, `render_frame(...)` and
    `render_trajectory(poses, ...)` draw figures (available whatever the `render_mode`).

    ## Version History

    - v0: initial version; winnable sampling, named action sets, progress reward, time
      penalty, robot frame (all optional except the winnability check, which only removes
      pairs no policy can win); generated worlds (`scenario="random"`).

    ## Example

    >>> import gymnasium as gym
    >>> import robotnav_env
    >>> env = gym.make("RobotNav-v0", mode="PoseAndLocalMapInline")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, obs.dtype
    ((124,), dtype('float32'))
    >>> [round(float(v), 4) for v in obs[:3]]  # goal straight ahead at 45 deg, heading pi/4
    [0.7071, 0.7071, 0.25]
    >>> obs, reward, terminated, truncated, info = env.step(0)
    >>> round(reward, 4), terminated, [round(v, 4) for v in info["pose"][:2]]
    (-0.098, False, [1.5707, 1.5707])
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1.0 / DT))}

    def __init__(
        self,
        mode=Modes.PoseOnly,
        scenario="empty",
        obstacles=None,
        actions=None,
        start=None,
        goal=None,
        random_start_goal: bool = False,
        min_start_goal_distance: float = MIN_START_GOAL_DISTANCE,
        goal_radius: float = GOAL_RADIUS,
        distance_scale: float = DISTANCE_SCALE,
        collision_reward: float = COLLISION_REWARD,
        goal_reward: float = GOAL_REWARD,
        progress_scale: float = 0.0,
        time_penalty: float = 0.0,
        check_winnable: bool = True,
        frame: str = "world",
        map_size: int = 11,
        map_resolution: float = 0.25,
        render_mode: str | None = None,
        render_size: int = 480,
        render_local_map: bool = False,
        layouts="train",
        layout_seed: int | None = None,
        layout_every: int = 1,
        layout_gaps: str = "wide",
    ):
        super().__init__()
        self.mode = as_mode(mode)
        sc = self._world(scenario, obstacles, (layouts, layout_seed, layout_every, layout_gaps))
        self.scenario: Scenario = sc
        self.world_size = (sc.width, sc.height)
        self.actions = validate_actions(actions)

        self.map_size = check_int(map_size, "map_size", "an odd int >= 1", odd=True)
        self.map_resolution = check_positive(map_resolution, "map_resolution")
        self.goal_radius = check_positive(goal_radius, "goal_radius")
        self.min_start_goal_distance = check_real(
            min_start_goal_distance, "min_start_goal_distance", low=0.0
        )
        self.distance_scale = check_real(distance_scale, "distance_scale")
        self.collision_reward = check_real(collision_reward, "collision_reward")
        self.goal_reward = check_real(goal_reward, "goal_reward")
        self.progress_scale = check_real(progress_scale, "progress_scale")
        self.time_penalty = check_real(time_penalty, "time_penalty")
        self.random_start_goal = check_bool(random_start_goal, "random_start_goal")
        diagonal = math.hypot(*self.world_size)
        if self.random_start_goal and self.min_start_goal_distance >= diagonal:
            raise ValueError(
                f"min_start_goal_distance={self.min_start_goal_distance} m: no start/goal pair "
                f"of this {self.world_size[0]:g} x {self.world_size[1]:g} m world is that far "
                f"apart (its diagonal is {diagonal:.1f} m); use a smaller distance"
            )
        self.check_winnable = check_bool(check_winnable, "check_winnable")
        if frame not in FRAMES:
            raise ValueError(f"frame must be one of {list(FRAMES)}, got {frame!r}")
        self.frame = frame

        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.render_size = check_int(render_size, "render_size", "an int >= 16", low=16)
        self.render_local_map = check_bool(render_local_map, "render_local_map")

        self.default_start = self._default(start, sc.start, "start")
        self.default_goal = self._default(goal, sc.goal, "goal")
        if not self.random_start_goal:  # every reset uses the pair: a bad one fails here
            self._check_pair(self.default_start, self.default_goal)

        # --- spaces ---
        pose_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        n = self.map_size
        if self.mode is Modes.PoseOnly:
            self.observation_space = pose_space
        elif self.mode is Modes.PoseAndLocalMapInline:
            low = np.zeros(3 + n * n, dtype=np.float32)
            low[:3] = -1.0
            self.observation_space = spaces.Box(low, np.ones_like(low), dtype=np.float32)
        else:
            self.observation_space = spaces.Dict(
                {
                    "pose": pose_space,
                    "local_map": spaces.Box(0.0, 1.0, shape=(n, n), dtype=np.float32),
                }
            )
        self.action_space = spaces.Discrete(len(self.actions))

        self._build_space()
        self._build_map_geometry()

        self._goal = self.default_goal
        self._dist = math.hypot(
            self._goal[0] - self.default_start[0], self._goal[1] - self.default_start[1]
        )
        self._collided = False
        self._success = False
        self._bg_cache = None
        self._set_pose(*self.default_start)

    # ------------------------------------------------------------------ validation helpers
    def _world(self, scenario, obstacles, layout_args) -> Scenario:
        """The first world: a built-in or given scenario (``obstacles`` replacing its own), or
        for ``"random"`` the first layout of a :class:`~robotnav_env.layouts.LayoutSchedule`
        (``layout_args``: layouts, layout_seed, layout_every, layout_gaps)."""
        self._layouts = None
        self.layout_seed = None
        self.layout_gaps = layout_args[3]
        if isinstance(scenario, str) and scenario == "random":
            if obstacles is not None:
                raise ValueError("obstacles cannot be given with scenario='random'")
            self._layouts = LayoutSchedule(*layout_args[:3])
            self.layout_seed = self._layouts.current
            return generate_layout(self.layout_seed, gaps=self.layout_gaps)
        if layout_args != ("train", None, 1, "wide"):
            raise ValueError(
                "layouts, layout_seed, layout_every, layout_gaps need scenario='random'"
            )
        sc = get_scenario(scenario)
        if obstacles is not None:
            if isinstance(obstacles, str | bytes | dict):
                raise ValueError(f"obstacles must be a list of obstacle specs, got {obstacles!r}")
            sc = sc.with_obstacles(obstacles)
        return sc

    def _use_layout(self, seed: int) -> None:
        """Switch a ``scenario="random"`` env to layout ``seed`` (rebuilding its physics)."""
        if seed != self.layout_seed:
            self.scenario = generate_layout(seed, *self.world_size, gaps=self.layout_gaps)
            self.layout_seed = seed
            self._build_space()
            self._build_map_geometry()
            self._bg_cache = None

    def _default(self, given, own, what: str) -> tuple[float, ...]:
        """The default start or goal (``what``): ``given``, else the scenario's ``own``.

        Checked where it is used: a given one now (a bad argument fails early), the scenario's
        now when every reset uses it, else (``random_start_goal``) by a reset that does.
        """
        if given is None and self.random_start_goal:
            return own
        check = self._check_start if what == "start" else self._check_goal
        return check(own if given is None else given, what)

    def _check_start(self, value, what: str = "start") -> tuple[float, float, float]:
        x, y, th = check_point(self.scenario, value, 3, what)
        return (x, y, th)

    def _check_goal(self, value, what: str = "goal") -> tuple[float, float]:
        x, y = check_point(self.scenario, value, 2, what)
        return (x, y)

    def _check_pair(self, start, goal, allow_unwinnable: bool = False) -> None:
        d = math.hypot(goal[0] - start[0], goal[1] - start[1])
        if d < self.goal_radius:
            raise ValueError(
                f"start {start!r} is already within goal_radius={self.goal_radius:g} m of "
                f"goal {goal!r}"
            )
        if self.check_winnable and not allow_unwinnable:
            ok, why = winnable(self.scenario, start, goal, self.actions, self.goal_radius)
            if not ok:
                raise ValueError(
                    f"start {tuple(start)!r} / goal {tuple(goal)!r} is not winnable with actions "
                    f"{self.actions!r}: {why}; pass reset(options={{'allow_unwinnable': True}}) "
                    "or check_winnable=False to use it anyway"
                )

    # ------------------------------------------------------------------ world construction
    def _build_space(self) -> None:
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        static = space.static_body
        w, h = self.world_size
        t = WALL_THICKNESS
        walls = [
            (-t, -t, 0.0, h + t),  # left
            (w, -t, w + t, h + t),  # right
            (0.0, -t, w, 0.0),  # bottom
            (0.0, h, w, h + t),  # top
        ]
        shapes = []
        for x0, y0, x1, y1 in walls:
            shapes.append(pymunk.Poly(static, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]))
        for obs in self.scenario.obstacles:
            if hasattr(obs, "radius"):
                shapes.append(pymunk.Circle(static, obs.radius, offset=(obs.cx, obs.cy)))
            else:
                x0, y0, x1, y1 = obs.bounds
                shapes.append(pymunk.Poly(static, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]))
        for s in shapes:
            s.collision_type = _STATIC_COLLISION_TYPE
        space.add(*shapes)

        body = pymunk.Body(1.0, pymunk.moment_for_circle(1.0, 0.0, ROBOT_RADIUS))
        shape = pymunk.Circle(body, ROBOT_RADIUS)
        shape.collision_type = _ROBOT_COLLISION_TYPE
        shape.filter = pymunk.ShapeFilter(categories=_ROBOT_CATEGORY)
        # queries for "is anything static near the robot" skip the robot's own shape
        self._static_filter = pymunk.ShapeFilter(
            mask=pymunk.ShapeFilter.ALL_MASKS() ^ _ROBOT_CATEGORY
        )
        space.add(body, shape)

        def _begin(arbiter, _space, _data):
            self._collided = True
            arbiter.process_collision = False  # keep the robot where it touched

        space.on_collision(_ROBOT_COLLISION_TYPE, _STATIC_COLLISION_TYPE, begin=_begin)
        self._space = space
        self._body = body
        self._robot_shape = shape

    def _build_map_geometry(self) -> None:
        n, res = self.map_size, self.map_resolution
        c = n // 2
        self._map_offsets = (np.arange(n, dtype=np.float64) - c) * res
        self._map_offsets_list = [float(o) for o in self._map_offsets]
        # robot frame: cell [i, j] lies (c - i) * res ahead and (j - c) * res to the right
        ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        self._ahead = ((c - ii) * res).astype(np.float64)
        self._right = ((jj - c) * res).astype(np.float64)
        self._window_radius = math.sqrt(2.0) * c * res  # centre to the farthest cell centre
        self._map_obstacles = []
        for o in self.scenario.obstacles:
            circle = hasattr(o, "radius")
            extra = (o.cx, o.cy, o.radius**2) if circle else (0.0, 0.0, 0.0)
            self._map_obstacles.append((*o.bounds, circle, *extra))

    # ------------------------------------------------------------------ state helpers
    def _set_pose(self, x: float, y: float, theta: float) -> None:
        body = self._body
        # Re-adding the robot shape clears contact state left over from a previous episode.
        self._space.remove(self._robot_shape)
        body.position = (x, y)
        body.angle = theta
        body.velocity = (0.0, 0.0)
        body.angular_velocity = 0.0
        self._space.add(self._robot_shape)
        self._space.reindex_shapes_for_body(body)
        self._collided = False
        self._success = False

    def teleport(self, pose, goal=None) -> None:
        """Put the robot at ``pose`` ``(x, y, theta)`` (and the goal at ``goal``), unchecked.

        For searches and tests that branch from arbitrary states: no clearance or winnability
        check, the collision and success flags are cleared. Episodes should start with
        :meth:`reset`.
        """
        if goal is not None:
            self._goal = (float(goal[0]), float(goal[1]))
        x, y, th = (float(v) for v in pose)
        self._set_pose(x, y, th)
        self._dist = math.hypot(self._goal[0] - x, self._goal[1] - y)

    @property
    def pose(self) -> tuple[float, float, float]:
        """Robot pose ``(x, y, theta)``, theta wrapped to ``[-pi, pi)``."""
        x, y = self._body.position
        return (float(x), float(y), wrap_angle(self._body.angle))

    @property
    def goal(self) -> tuple[float, float]:
        """Current goal ``(x, y)``."""
        return self._goal

    def local_map(self, x: float | None = None, y: float | None = None) -> np.ndarray:
        """Occupancy grid (``map_size x map_size`` float32, 1 = occupied) centred at ``(x, y)``.

        Defaults to the robot position. World-aligned; row 0 is ``+y`` (top), column 0 is
        ``-x`` (left); cell ``[i, j]`` is centred at ``(x + (j-c)*res, y - (i-c)*res)``.
        """
        if x is None or y is None:
            px, py = self._body.position
            x = px if x is None else x
            y = py if y is None else y
        n = self.map_size
        half = 0.5 * self.map_resolution
        offs = self._map_offsets_list
        # cell bounds, increasing: columns j left to right; rows i = n - 1 - k bottom to top
        xlo = [x + o - half for o in offs]
        xhi = [x + o + half for o in offs]
        ylo = [y + o - half for o in offs]
        yhi = [y + o + half for o in offs]
        w, h = self.world_size
        occ = np.zeros((n, n), dtype=np.float32)
        # outside the world rectangle: cells with lo < 0 or hi > size
        j = bisect.bisect_left(xlo, 0.0)
        if j:
            occ[:, :j] = 1.0
        j = bisect.bisect_right(xhi, w)
        if j < n:
            occ[:, j:] = 1.0
        k = bisect.bisect_left(ylo, 0.0)
        if k:
            occ[n - k :, :] = 1.0
        k = bisect.bisect_right(yhi, h)
        if k < n:
            occ[: n - k, :] = 1.0
        # positive-area overlap with a box: lo_cell < hi_box and hi_cell > lo_box on both axes
        x_min, x_max, y_min, y_max = xlo[0], xhi[-1], ylo[0], yhi[-1]
        for bx0, by0, bx1, by1, is_circle, cx, cy, r2 in self._map_obstacles:
            if bx0 > x_max or bx1 < x_min or by0 > y_max or by1 < y_min:
                continue  # wholly outside the window
            j0, j1 = bisect.bisect_right(xhi, bx0), bisect.bisect_left(xlo, bx1)
            k0, k1 = bisect.bisect_right(yhi, by0), bisect.bisect_left(ylo, by1)
            if not is_circle:
                if j0 < j1 and k0 < k1:
                    occ[n - k1 : n - k0, j0:j1] = 1.0
                continue
            # circle: the cell's nearest point to the centre is inside the disc (one more cell
            # each side, so rounding at an exact edge decides as the formula does)
            j0, j1, k0, k1 = max(j0 - 1, 0), min(j1 + 1, n), max(k0 - 1, 0), min(k1 + 1, n)
            if j0 >= j1 or k0 >= k1:
                continue
            ddx = [(min(max(cx, xlo[jj]), xhi[jj]) - cx) ** 2 for jj in range(j0, j1)]
            for kk in range(k0, k1):
                ddy = (min(max(cy, ylo[kk]), yhi[kk]) - cy) ** 2
                row = occ[n - 1 - kk]
                for jj, dx2 in enumerate(ddx, j0):
                    if dx2 + ddy < r2:
                        row[jj] = 1.0
        return occ

    def local_map_robot(self) -> np.ndarray:
        """Occupancy grid in the robot frame (``frame="robot"``): heading up, row 0 ahead.

        Cell ``[i, j]`` is centred ``(c - i) * res`` ahead of the robot and ``(j - c) * res``
        to its right (``c = map_size // 2``); it is occupied (1) when a wall or obstacle
        comes closer than half a cell to its centre, or the centre lies outside the world.
        """
        x, y = self._body.position
        th = self._body.angle
        cs, sn = math.cos(th), math.sin(th)
        px = x + self._ahead * cs + self._right * sn
        py = y + self._ahead * sn - self._right * cs
        half = 0.5 * self.map_resolution
        reach = self._window_radius + half  # only what can reach a cell matters
        w, h = self.world_size
        # occupied: outside the world, or a wall / obstacle within half a cell of the centre
        occ = (px < half) | (py < half) | (px > w - half) | (py > h - half)
        for o in self.scenario.obstacles:
            if point_clearance_to(o, x, y) < reach:
                if hasattr(o, "radius"):
                    occ |= (px - o.cx) ** 2 + (py - o.cy) ** 2 < (o.radius + half) ** 2
                else:
                    dx = np.maximum(np.abs(px - o.cx) - 0.5 * o.width, 0.0)
                    dy = np.maximum(np.abs(py - o.cy) - 0.5 * o.height, 0.0)
                    occ |= dx * dx + dy * dy < half * half
        return occ.astype(np.float32)

    def _pose_obs(self) -> np.ndarray:
        x, y = self._body.position
        dx, dy = self._goal[0] - x, self._goal[1] - y
        if self.frame == "robot":
            th = self._body.angle
            cs, sn = math.cos(th), math.sin(th)
            dx, dy = dx * cs + dy * sn, dy * cs - dx * sn
        d = math.hypot(dx, dy)
        if d > 0.0:
            ux = min(1.0, max(-1.0, dx / d))
            uy = min(1.0, max(-1.0, dy / d))
        else:
            ux = uy = 0.0
        th = min(1.0, max(-1.0, wrap_angle(self._body.angle) / math.pi))
        return np.array((ux, uy, th), dtype=np.float32)

    def _get_obs(self):
        pose = self._pose_obs()
        if self.mode is Modes.PoseOnly:
            return pose
        grid = self.local_map() if self.frame == "world" else self.local_map_robot()
        if self.mode is Modes.PoseAndLocalMapInline:
            return np.concatenate((pose, grid.ravel()))
        return {"pose": pose, "local_map": grid}

    def _get_info(self) -> dict:
        x, y, th = self.pose
        info = {
            "distance": math.hypot(self._goal[0] - x, self._goal[1] - y),
            "is_success": self._success,
            "collision": self._collided,
            "pose": (x, y, th),
            "goal": self._goal,
        }
        if self._layouts is not None:
            info["layout_seed"] = self.layout_seed
        return info

    def _sample_start_goal(self, start, goal, check: bool = True):
        """Sample the missing start and/or goal (:func:`robotnav_env.winnable.sample_start_goal`
        with ``self.np_random``); with ``check_winnable``, only winnable pairs."""
        far = max(self.min_start_goal_distance, self.goal_radius)
        pair = sample_start_goal(self.scenario, self.np_random, self.actions, far, start, goal,
                                 check)  # fmt: skip
        if pair is None:
            raise RuntimeError(
                "could not sample a free, winnable start/goal pair; lower "
                f"min_start_goal_distance (= {self.min_start_goal_distance} m), remove "
                "obstacles or change the actions"
            )
        return pair

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = {} if options is None else dict(options)
        valid = {"start", "goal", "random", "allow_unwinnable"}
        valid |= {"layout_seed"} if self._layouts is not None else set()
        unknown = set(options) - valid
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; valid: {sorted(valid)}")
        if self._layouts is not None:
            self._use_layout(self._layouts.pick(self.np_random, options.get("layout_seed")))
        allow = check_bool(options.get("allow_unwinnable", False), "options['allow_unwinnable']")
        start = options.get("start")
        goal = options.get("goal")
        start = None if start is None else self._check_start(start)
        goal = None if goal is None else self._check_goal(goal)
        if check_bool(options.get("random", self.random_start_goal), "options['random']"):
            check = self.check_winnable and not allow
            survives = start is None or start_survives(self.scenario, start, self.actions)
            if check and not survives:
                self._check_pair(start, goal or (math.inf, math.inf))  # raises, saying why
            start, goal = self._sample_start_goal(start, goal, check)
            self._check_pair(start, goal, allow_unwinnable=True)  # checked while sampling
        else:
            start = self._check_start(self.default_start) if start is None else start
            goal = self._check_goal(self.default_goal) if goal is None else goal
            self._check_pair(start, goal, allow)
        self._goal = goal
        self._set_pose(*start)
        self._dist = math.hypot(goal[0] - start[0], goal[1] - start[1])
        return self._get_obs(), self._get_info()

    def step(self, action):
        try:
            v, omega = self.actions[int(action)]
            if int(action) != action or int(action) < 0:
                raise IndexError
        except (IndexError, TypeError, ValueError):
            raise ValueError(
                f"action must be an int in [0, {len(self.actions) - 1}], got {action!r}"
            ) from None
        body = self._body
        space = self._space
        # A crashed robot stays stuck (and keeps reporting the collision) until reset().
        if self._collided:
            substeps = 0
        elif (
            space.point_query_nearest(
                body.position, ROBOT_RADIUS + abs(v) * DT + 0.01, self._static_filter
            )
            is None
        ):
            # Nothing static within reach of this step: no contact is possible, so one pymunk
            # step of DT along the whole arc's chord lands on the same exact pose.
            substeps = 1
        else:
            substeps = PHYSICS_SUBSTEPS
        h = DT / max(substeps, 1)
        half_turn = 0.5 * omega * h
        # Exact unicycle integration: over a sub-step the chord has length
        # v*h*sinc(omega*h/2) and points along the mid-sub-step heading.
        speed = v * (math.sin(half_turn) / half_turn if half_turn != 0.0 else 1.0)
        for _ in range(substeps):
            heading = body.angle + half_turn
            body.velocity = (speed * math.cos(heading), speed * math.sin(heading))
            body.angular_velocity = omega
            space.step(h)
            if self._collided:
                body.velocity = (0.0, 0.0)
                body.angular_velocity = 0.0
                break

        x, y = body.position
        dist = math.hypot(self._goal[0] - x, self._goal[1] - y)
        if self._collided:
            reward, terminated = self.collision_reward, True
        elif dist < self.goal_radius:
            self._success = True
            reward, terminated = self.goal_reward, True
        else:
            reward = -self.distance_scale * dist - self.time_penalty
            if self.progress_scale:
                reward += self.progress_scale * (self._dist - dist)
            terminated = False
        self._dist = dist
        return self._get_obs(), float(reward), terminated, False, self._get_info()

    # ------------------------------------------------------------------ rendering
    def render(self):
        """RGB frame (``H x W x 3`` uint8) when ``render_mode == "rgb_array"``, else None."""
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without render_mode; make the env with render_mode='rgb_array'"
            )
            return None
        return self.render_frame()

    def render_background(self) -> np.ndarray:
        """Frame with only the floor, walls and obstacles (no robot, no goal)."""
        from . import rendering

        if self._bg_cache is None:
            self._bg_cache = rendering.draw_background(self)
        return self._bg_cache.copy()

    def render_frame(
        self,
        show_robot: bool = True,
        show_goal: bool = True,
        show_local_map: bool | None = None,
    ) -> np.ndarray:
        """Frame of the current state; ``show_local_map`` defaults to ``render_local_map``."""
        from . import rendering

        frame = self.render_background()
        if show_local_map is None:
            show_local_map = self.render_local_map
        if show_local_map:
            rendering.draw_local_map(self, frame)
        if show_goal:
            rendering.draw_goal(self, frame, self._goal)
        if show_robot:
            rendering.draw_robot(self, frame, self.pose)
        return frame

    def render_trajectory(
        self,
        poses,
        frame: np.ndarray | None = None,
        color=(220, 50, 40),
        thickness: int = 2,
        goal=None,
        show_robot: bool = True,
    ) -> np.ndarray:
        """Draw a trajectory onto ``frame`` (a copy is returned) or onto the background.

        ``poses`` is a sequence of ``(x, y)`` or ``(x, y, theta)`` (e.g. ``info["pose"]`` of
        every step, plus the reset pose). The start is marked by a hollow circle, the final
        pose by the robot outline with its heading (if ``show_robot``), and ``goal``
        (``(x, y)``) by a goal disc in ``color``. Call it several times on the same frame to
        overlay several start/goal pairs.
        """
        from . import rendering

        frame = self.render_background() if frame is None else np.array(frame, copy=True)
        return rendering.draw_trajectory(self, frame, poses, color, thickness, goal, show_robot)

    def close(self):
        self._bg_cache = None
