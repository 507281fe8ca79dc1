"""Tests for robotnav_env: kinematics, rewards, observations, local map, seeding, API."""

from __future__ import annotations

import math
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import robotnav_env
from robotnav_env import (
    DEFAULT_ACTIONS,
    DT,
    ROBOT_RADIUS,
    Box,
    Circle,
    Modes,
    RobotNavEnv,
)

FAR_GOAL = (9.0, 9.0)


def _drive(env, action, n):
    """Step ``n`` times with ``action``; return the list of step results."""
    out = []
    for _ in range(n):
        out.append(env.step(action))
    return out


# ---------------------------------------------------------------------------
# Kinematics
# ---------------------------------------------------------------------------


def test_forward_moves_v_t_along_heading():
    env = RobotNavEnv()
    x0, y0, th0 = 2.0, 3.0, 0.6
    env.reset(options={"start": (x0, y0, th0), "goal": FAR_GOAL})
    n = 25
    res = _drive(env, 0, n)
    assert not any(r[2] for r in res)
    v, omega = DEFAULT_ACTIONS[0]
    assert omega == 0.0
    t = n * DT
    x, y, th = res[-1][4]["pose"]
    # hand check of the expected end point: 2.5 m at 0.6 rad from (2, 3)
    assert (2.0 + 2.5 * math.cos(0.6), 3.0 + 2.5 * math.sin(0.6)) == pytest.approx(
        (4.063340, 4.411606), abs=1e-6
    )
    assert x == pytest.approx(x0 + v * t * math.cos(th0), rel=1e-9)
    assert y == pytest.approx(y0 + v * t * math.sin(th0), rel=1e-9)
    assert th == pytest.approx(th0, abs=1e-12)


@pytest.mark.parametrize("action", [1, 2])
def test_turn_changes_heading_by_omega_t_along_arc(action):
    env = RobotNavEnv()
    x0, y0, th0 = 5.0, 5.0, -0.4
    env.reset(options={"start": (x0, y0, th0), "goal": FAR_GOAL})
    n = 7
    res = _drive(env, action, n)
    assert not res[-1][2]
    v, omega = DEFAULT_ACTIONS[action]
    t = n * DT
    x, y, th = res[-1][4]["pose"]
    assert th == pytest.approx(th0 + omega * t, abs=1e-9)  # no wrap needed here
    rad = v / omega
    assert x == pytest.approx(x0 + rad * (math.sin(th0 + omega * t) - math.sin(th0)), abs=1e-9)
    assert y == pytest.approx(y0 - rad * (math.cos(th0 + omega * t) - math.cos(th0)), abs=1e-9)
    # chord length 2 r sin(omega t / 2)
    chord = math.hypot(x - x0, y - y0)
    assert chord == pytest.approx(2 * abs(rad) * math.sin(abs(omega) * t / 2), rel=1e-9)


def test_custom_actions_rotate_in_place_and_backward():
    env = RobotNavEnv(actions=[(0.0, 2.0), (-0.5, 0.0)])
    assert env.action_space.n == 2
    env.reset(options={"start": (5.0, 5.0, 0.0), "goal": FAR_GOAL})
    _, _, _, _, info = _drive(env, 0, 5)[-1]
    assert info["pose"] == pytest.approx((5.0, 5.0, 1.0), abs=1e-9)  # 2 rad/s * 0.5 s
    _, _, _, _, info = _drive(env, 1, 4)[-1]  # back 0.2 m along heading 1 rad
    assert info["pose"][:2] == pytest.approx(
        (5.0 - 0.2 * math.cos(1.0), 5.0 - 0.2 * math.sin(1.0)), abs=1e-9
    )


# ---------------------------------------------------------------------------
# Termination and rewards
# ---------------------------------------------------------------------------


def test_hitting_wall_terminates_with_collision_reward():
    env = RobotNavEnv(collision_reward=-123.0)
    env.reset(options={"start": (1.0, 5.0, math.pi), "goal": FAR_GOAL})
    # 0.75 m to the wall at 0.1 m per step: steps 1-7 are free, step 8 touches the wall
    for k in range(7):
        _, r, term, trunc, info = env.step(0)
        assert not term and not trunc
        assert r == pytest.approx(-0.01 * info["distance"])
        assert info["pose"][0] == pytest.approx(1.0 - 0.1 * (k + 1))
    _, r, term, trunc, info = env.step(0)
    assert term and not trunc
    assert r == -123.0
    assert info["collision"] and not info["is_success"]
    # the robot stopped where it touched the wall (sub-step of 1 cm)
    assert ROBOT_RADIUS - 0.011 < info["pose"][0] <= ROBOT_RADIUS + 1e-9
    # stepping on without reset: the robot stays stuck and the collision repeats
    _, r2, term2, _, info2 = env.step(0)
    assert term2 and r2 == -123.0 and info2["pose"] == info["pose"]
    # reset clears the contact: driving away from the wall works again
    env.reset(options={"start": (1.0, 5.0, 0.0), "goal": FAR_GOAL})
    _, _, term3, _, info3 = env.step(0)
    assert not term3 and not info3["collision"]


def test_hitting_obstacle_terminates():
    env = RobotNavEnv(scenario="obstacles")
    # central box spans x in [4, 6]; start 1 m left of it facing +x: the brief's forward-only
    # arcs cannot avoid it (no free turning circle), so the pair must be allowed explicitly
    opts = {"start": (3.0, 5.5, 0.0), "goal": FAR_GOAL}
    with pytest.raises(ValueError, match="not winnable"):
        env.reset(options=opts)
    env.reset(options={**opts, "allow_unwinnable": True})
    steps = 0
    term = False
    while not term and steps < 20:
        _, r, term, _, info = env.step(0)
        steps += 1
    assert term and info["collision"] and r == env.collision_reward
    assert steps == 8  # contact when x >= 4 - 0.25 = 3.75, reached during step 8
    assert info["pose"][0] == pytest.approx(3.75, abs=0.011)


def test_reaching_goal_terminates_with_bonus():
    env = RobotNavEnv(goal_reward=77.0)
    env.reset(options={"start": (5.0, 5.0, 0.0), "goal": (6.05, 5.0)})
    results = _drive(env, 0, 7)  # distances 0.95, ..., 0.45, then 0.35 < 0.4
    for _, r, term, _, info in results[:-1]:
        assert not term and r == pytest.approx(-0.01 * info["distance"])
    _, r, term, trunc, info = results[-1]
    assert term and not trunc and r == 77.0
    assert info["is_success"] and not info["collision"]
    assert info["distance"] == pytest.approx(0.35)


def test_crashing_never_pays_with_defaults():
    env = RobotNavEnv()  # empty scenario, default start heads straight to the goal
    w, h = env.world_size
    max_steps = robotnav_env.MAX_EPISODE_STEPS
    worst_penalty = max_steps * env.distance_scale * math.hypot(w, h)
    # analytic bounds: every crash returns <= collision_reward (penalties are <= 0)
    best_crash_bound = env.collision_reward
    assert env.goal_reward - worst_penalty > best_crash_bound  # worst goal beats best crash
    assert -worst_penalty > best_crash_bound  # even a time-out beats any crash

    # simulated: straight to the goal from the default start
    env.reset()
    goal_return, steps = 0.0, 0
    while True:
        _, r, term, _, info = env.step(0)
        goal_return += r
        steps += 1
        if term:
            break
    assert info["is_success"] and steps < max_steps
    # simulated: nearest wall (x=0 or y=0, 1.5 m away) at full speed from the default start
    x0, y0, _ = env.default_start
    nearest = min(x0, y0, w - x0, h - y0)
    v_max = max(v for v, _ in env.actions)
    steps_to_crash = math.ceil((nearest - ROBOT_RADIUS) / (v_max * DT))
    env.reset(options={"start": (x0, y0, -math.pi / 2)})
    crash_return, steps, term = 0.0, 0, False
    while not term and steps < 100:
        _, r, term, _, info = env.step(0)
        crash_return += r
        steps += 1
    assert info["collision"] and steps == steps_to_crash
    assert crash_return <= best_crash_bound
    assert goal_return > crash_return
    assert goal_return > env.goal_reward - worst_penalty


# ---------------------------------------------------------------------------
# Observations
# ---------------------------------------------------------------------------


def test_pose_only_observation_formula():
    env = RobotNavEnv(mode=Modes.PoseOnly)
    obs, info = env.reset(options={"start": (2.0, 3.0, 0.5), "goal": (6.0, 6.0)})
    # d = (4, 3), |d| = 5 -> (0.8, 0.6); 0.5 / pi = 0.1591549
    assert obs.dtype == np.float32 and obs.shape == (3,)
    np.testing.assert_allclose(obs, [0.8, 0.6, 0.1591549], atol=1e-6)
    assert info["distance"] == pytest.approx(5.0)
    # heading 4 rad wraps to 4 - 2 pi = -2.2831853 -> / pi = -0.7267605
    obs, _ = env.reset(options={"start": (7.0, 2.0, 4.0), "goal": (4.0, 6.0)})
    np.testing.assert_allclose(obs, [-0.6, 0.8, -0.7267605], atol=1e-6)


def test_local_map_marks_obstacles_in_expected_cells():
    obstacles = [Box(6.0, 5.0, 0.2, 0.2), Circle(5.0, 4.0, 0.1)]
    env = RobotNavEnv(mode="PoseAndLocalMapInline", obstacles=obstacles, goal=FAR_GOAL)
    obs, _ = env.reset(options={"start": (5.0, 5.0, 0.3)})
    assert env.map_size == 11 and env.map_resolution == 0.25
    assert obs.shape == (3 + 121,)
    grid = obs[3:].reshape(11, 11)
    c = 5
    assert grid[c, c + 4] == 1.0  # box 1 m east (+x): 4 cells right of centre
    assert grid[c + 4, c] == 1.0  # circle 1 m south (-y): 4 rows down (row 0 is +y)
    assert grid[c, c - 4] == 0.0  # west is free
    assert grid[c - 4, c] == 0.0  # north is free
    assert grid.sum() == 2.0
    np.testing.assert_array_equal(grid, env.local_map())


def test_local_map_outside_world_is_occupied():
    env = RobotNavEnv(mode=Modes.PoseAndLocalMap2D, goal=FAR_GOAL)
    obs, _ = env.reset(options={"start": (0.6, 5.0, 0.0)})
    grid = obs["local_map"]
    assert grid.shape == (11, 11)
    # column j spans x = 0.6 + (j - 5) * 0.25 +- 0.125: columns 0..3 reach x < 0
    assert (grid[:, :4] == 1.0).all()
    assert (grid[:, 4:] == 0.0).all()
    np.testing.assert_array_equal(obs["pose"], env._pose_obs())


# ---------------------------------------------------------------------------
# Seeding, checker, registration
# ---------------------------------------------------------------------------


def _rollout(seed, n=300):
    env = RobotNavEnv(mode="PoseAndLocalMapInline", scenario="obstacles", random_start_goal=True)
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(n):
        obs, r, term, trunc, _ = env.step(env.action_space.sample())
        out.append(obs)
        if term or trunc:
            obs, _ = env.reset()
            out.append(obs)
    return np.stack(out)


def test_same_seed_same_episode():
    a, b, c = _rollout(3), _rollout(3), _rollout(4)
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_random_start_goal_respects_constraints():
    env = RobotNavEnv(scenario="obstacles", min_start_goal_distance=4.0)
    env.reset(seed=0)
    need = ROBOT_RADIUS + robotnav_env.CLEARANCE_MARGIN
    for _ in range(50):
        _, info = env.reset(options={"random": True})
        x, y, th = info["pose"]
        gx, gy = info["goal"]
        assert math.hypot(gx - x, gy - y) >= 4.0
        assert robotnav_env.clearance(env.scenario, x, y) >= need
        assert robotnav_env.clearance(env.scenario, gx, gy) >= need
        assert -math.pi <= th < math.pi
    # explicit values are kept when the rest is sampled
    _, info = env.reset(options={"random": True, "goal": (8.5, 8.5)})
    assert info["goal"] == (8.5, 8.5)


@pytest.mark.parametrize("mode", list(Modes))
def test_check_env(mode):
    env = gym.make("RobotNav-v0", mode=mode, scenario="obstacles", render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)


def test_registered_env_truncates_at_time_limit():
    # spin in place forever (never reaches the goal, so the winnability check is off)
    env = gym.make("RobotNav-v0", actions=[(0.0, 1.0)], check_winnable=False)
    assert env.spec.max_episode_steps == robotnav_env.MAX_EPISODE_STEPS == 500
    env.reset(seed=0)
    steps, term, trunc = 0, False, False
    while not (term or trunc) and steps < 600:
        _, _, term, trunc, _ = env.step(0)
        steps += 1
    assert trunc and not term and steps == 500


def test_import_is_light():
    code = "import sys, robotnav_env; print('cv2' in sys.modules, 'pygame' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


# ---------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "options, match",
    [
        ({"start": (11.0, 5.0, 0.0)}, r"start .*outside the world"),
        ({"start": (5.0, 5.0, 0.0)}, r"start .*too close to an obstacle"),  # inside central box
        ({"start": (3.0, 5.5)}, r"start must be \(x, y, theta\)"),
        ({"goal": (0.1, 5.0)}, r"goal .*too close"),
        ({"goal": (5.0, -1.0)}, r"goal .*outside the world"),
        ({"goal": (float("nan"), 1.0)}, r"goal must be"),
        ({"start": (8.4, 8.4, 0.0), "goal": (8.5, 8.5)}, r"within goal_radius"),
        ({"colour": "red"}, r"unknown reset option"),
    ],
)
def test_bad_start_goal_raise(options, match):
    env = RobotNavEnv(scenario="obstacles")
    with pytest.raises(ValueError, match=match):
        env.reset(options=options)


def test_bad_scenario_lists_valid_ones():
    with pytest.raises(ValueError, match=r"unknown scenario 'maze'.*'empty', 'obstacles'"):
        RobotNavEnv(scenario="maze")
    with pytest.raises(ValueError, match="unknown mode"):
        RobotNavEnv(mode="Pixels")


@pytest.mark.parametrize(
    "actions, match",
    [
        ([], "non-empty"),
        ("forward", "non-empty list"),
        ([(1.0,)], r"actions\[0\] must be a \(v, omega\) pair"),
        ([(1.0, 0.0), ("a", 1.0)], r"actions\[1\].*'a' is not a real number"),
        ([(1.0, float("inf"))], "not finite"),
        ([(3.0, 0.0)], "MAX_WHEEL_SPEED"),
        (5, "non-empty list"),
    ],
)
def test_bad_actions_raise(actions, match):
    with pytest.raises(ValueError, match=match):
        RobotNavEnv(actions=actions)


def test_bad_constructor_values_raise():
    with pytest.raises(ValueError, match="map_size"):
        RobotNavEnv(map_size=10)
    with pytest.raises(ValueError, match="map_resolution"):
        RobotNavEnv(map_resolution=0.0)
    with pytest.raises(ValueError, match=r"start .*too close"):
        RobotNavEnv(obstacles=[Circle(1.5, 1.5, 0.5)])  # covers the default start
    with pytest.raises(ValueError, match="invalid obstacle spec"):
        RobotNavEnv(obstacles=[("triangle", 1.0, 2.0)])
    with pytest.raises(ValueError, match="obstacles=5 must be a list of obstacle specs"):
        RobotNavEnv(obstacles=5)
    env = RobotNavEnv()
    env.reset()
    with pytest.raises(ValueError, match="action must be an int"):
        env.step(3)


def test_default_pose_is_checked_only_where_it_is_used():
    covers_goal = [Box(8.5, 8.5, 1.0, 1.0)]  # the scenario's default goal lies inside it
    with pytest.raises(ValueError, match=r"goal .*too close"):
        gym.make("RobotNav-v0", obstacles=covers_goal)  # every reset would use it
    env = gym.make("RobotNav-v0", obstacles=covers_goal, random_start_goal=True)
    need = ROBOT_RADIUS + robotnav_env.CLEARANCE_MARGIN
    for seed in range(5):
        _, info = env.reset(seed=seed)
        assert robotnav_env.clearance(env.unwrapped.scenario, *info["goal"]) >= need
    with pytest.raises(ValueError, match=r"goal .*too close"):
        env.reset(options={"random": False})  # the default goal is used here
    _, info = env.reset(options={"random": False, "goal": (5.0, 8.0)})
    assert info["goal"] == (5.0, 8.0)


# ---------------------------------------------------------------------------
# Rendering
# ---------------------------------------------------------------------------


def test_render_rgb_array_and_trajectory():
    env = gym.make(
        "RobotNav-v0", scenario="obstacles", render_mode="rgb_array", render_local_map=True
    )
    _, info = env.reset(seed=0)
    poses = [info["pose"]]
    for _ in range(10):
        _, _, _, _, info = env.step(1)
        poses.append(info["pose"])
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    u = env.unwrapped
    bg = u.render_background()
    assert bg.shape == frame.shape and not np.array_equal(bg, frame)
    traj = u.render_trajectory(poses, goal=u.goal)
    assert traj.shape == frame.shape and not np.array_equal(traj, bg)
    again = u.render_trajectory([p[:2] for p in poses], frame=traj, color=(0, 0, 255))
    assert again.shape == frame.shape
    # the robot is drawn at its pose (north-up: row = (height - y) * px_per_m)
    x, y, _ = u.pose
    s = 480 / 10.0
    row, col = int((10.0 - y) * s), int(x * s)
    assert tuple(frame[row, col]) != tuple(bg[row, col])
    with pytest.warns(UserWarning, match="render_mode"):
        assert RobotNavEnv().render() is None
