"""RobotNav: every sampled start/goal is winnable (checked by independent searches), explicit
unwinnable pairs are refused, strict constructor types, the extra reward terms, action sets."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import robotnav_env
from dqnlib.robotnav_eval import HARD_CASES, search_path, survives_exhaustive
from robotnav_env import ROTATE_ACTIONS, RobotNavEnv
from robotnav_env.winnable import start_survives


def _replay(env, start, goal, actions) -> dict:
    """Run ``actions`` from a fresh reset; return the last info."""
    env.reset(options={"start": start, "goal": goal})
    info: dict = {}
    for k, a in enumerate(actions):
        _, _, term, trunc, info = env.step(a)
        if term or trunc:
            assert k == len(actions) - 1, "episode ended before the planned sequence did"
    return info


@pytest.mark.parametrize("actions", ["default", "rotate", "creep"])
@pytest.mark.parametrize("scenario", ["empty", "obstacles"])
def test_sampled_pairs_are_winnable_by_independent_search(scenario, actions):
    # A* over the real env's steps (pymunk physics, not the env's own geometric check) finds an
    # action sequence into the goal for every sampled pair; replaying it from reset succeeds.
    env = gym.make("RobotNav-v0", scenario=scenario, actions=actions, random_start_goal=True)
    for seed in range(8):
        _, info = env.reset(seed=20_000 + seed)
        start, goal = info["pose"], info["goal"]
        path = search_path(env, start, goal)
        assert path is not None, (start, goal)
        last = _replay(env, start, goal, path)
        assert last["is_success"] and not last["collision"]


def test_sampled_starts_survive_exhaustive_search_with_the_briefs_actions():
    env = gym.make("RobotNav-v0", scenario="obstacles", random_start_goal=True)
    for seed in range(40):
        _, info = env.reset(seed=30_000 + seed)
        assert survives_exhaustive(env, info["pose"], depth=12), info["pose"]


def test_the_check_never_passes_a_doomed_start():
    # Without the check (the old sampler) some uniform starts collide whatever the agent does;
    # the exhaustive search finds them and the env's check rejects every one of them.
    env = gym.make(
        "RobotNav-v0", scenario="obstacles", random_start_goal=True, check_winnable=False
    )
    u = env.unwrapped
    doomed = 0
    for seed in range(150):
        _, info = env.reset(seed=seed)
        if not survives_exhaustive(env, info["pose"], depth=10):
            doomed += 1
            assert not start_survives(u.scenario, info["pose"], u.actions)
    assert doomed >= 3  # ~10 % of uniform starts are doomed with forward-only arcs


def test_explicit_unwinnable_pair_raises_and_can_be_allowed():
    start, goal = (0.45, 5.0, math.pi), (9.0, 5.0)  # 0.2 m from the left wall, facing it
    env = gym.make("RobotNav-v0")
    assert not survives_exhaustive(env, start, depth=10)  # all 3**10 sequences collide
    with pytest.raises(ValueError, match=r"not winnable.*allow_unwinnable"):
        env.reset(options={"start": start, "goal": goal})
    with pytest.raises(ValueError, match="not winnable"):  # also with a sampled goal
        env.reset(options={"start": start, "random": True})
    _, info = env.reset(options={"start": start, "goal": goal, "allow_unwinnable": True})
    assert info["pose"][:2] == pytest.approx(start[:2])
    lax = gym.make("RobotNav-v0", check_winnable=False)
    lax.reset(options={"start": start, "goal": goal})
    # turning on the spot makes the same pair winnable
    rot = gym.make("RobotNav-v0", actions="rotate")
    rot.reset(options={"start": start, "goal": goal})
    path = search_path(rot, start, goal)
    assert path is not None and _replay(rot, start, goal, path)["is_success"]


@pytest.mark.parametrize("scenario", ["empty", "obstacles"])
@pytest.mark.parametrize("actions", ["rotate", "creep"])
def test_hard_cases_are_valid_and_winnable_with_rotation(scenario, actions):
    env = gym.make("RobotNav-v0", scenario=scenario, actions=actions)
    for case in HARD_CASES[scenario]:
        env.reset(options={"start": case["start"], "goal": case["goal"]})
        assert search_path(env, case["start"], case["goal"]) is not None, case["name"]


# ---------------------------------------------------------------------------
# Constructor types
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"random_start_goal": 1}, r"random_start_goal must be a bool \(True or False\), got 1"),
        ({"random_start_goal": "yes"}, r"random_start_goal must be a bool.*'yes' \(str\)"),
        ({"check_winnable": None}, r"check_winnable must be a bool.*None"),
        ({"render_local_map": 0}, r"render_local_map must be a bool.*got 0 \(int\)"),
        ({"map_size": 11.0}, r"map_size must be an odd int >= 1, got 11.0 \(float\)"),
        ({"map_size": True}, r"map_size must be an odd int.*True \(bool\)"),
        ({"map_size": 10}, r"map_size must be an odd int >= 1, got 10"),
        ({"render_size": 480.0}, r"render_size must be an int >= 16, got 480.0 \(float\)"),
        ({"distance_scale": "0.01"}, r"distance_scale must be a finite number"),
        ({"progress_scale": float("nan")}, r"progress_scale must be a finite number"),
        ({"time_penalty": True}, r"time_penalty must be a finite number.*\(bool\)"),
        ({"min_start_goal_distance": -1.0}, r"min_start_goal_distance must be .*>= 0"),
        ({"actions": "spin"}, r"named sets \['creep', 'default', 'rotate'\]"),
    ],
)
def test_constructor_types_are_strict(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RobotNavEnv(**kwargs)


def test_numpy_scalars_are_accepted():
    env = RobotNavEnv(map_size=np.int64(7), random_start_goal=np.bool_(True), render_size=100)
    assert env.map_size == 7 and env.random_start_goal is True
    with pytest.raises(ValueError, match=r"options\['allow_unwinnable'\] must be a bool"):
        env.reset(options={"allow_unwinnable": "yes"})


# ---------------------------------------------------------------------------
# Reward terms and action sets
# ---------------------------------------------------------------------------


def test_progress_reward_and_time_penalty():
    opts = {"start": (2.0, 5.0, 0.0), "goal": (7.0, 5.0)}
    brief = RobotNavEnv()
    brief.reset(options=opts)
    assert brief.step(0)[1] == pytest.approx(-0.01 * 4.9)  # the brief's -0.01 * distance
    env = RobotNavEnv(distance_scale=0.0, progress_scale=10.0, time_penalty=0.05)
    env.reset(options=opts)
    assert env.step(0)[1] == pytest.approx(10.0 * 0.1 - 0.05)  # 0.1 m closer
    env.reset(options={"start": (2.0, 5.0, math.pi), "goal": (7.0, 5.0)})
    assert env.step(0)[1] == pytest.approx(-10.0 * 0.1 - 0.05)  # 0.1 m further away
    # terminal rewards are unchanged
    env.reset(options={"start": (6.55, 5.0, 0.0), "goal": (7.0, 5.0)})
    assert env.step(0)[1] == 100.0


def test_rotate_action_set_turns_on_the_spot():
    env = RobotNavEnv(actions="rotate")
    assert env.action_space.n == 5 and env.actions == ROTATE_ACTIONS
    assert env.actions[:3] == robotnav_env.DEFAULT_ACTIONS
    env.reset(options={"start": (5.0, 5.0, 0.0), "goal": (9.0, 9.0)})
    for _ in range(5):
        _, _, _, _, info = env.step(3)
    assert info["pose"] == pytest.approx((5.0, 5.0, 1.5), abs=1e-9)  # 3 rad/s for 0.5 s
    _, _, _, _, info = env.step(4)
    assert info["pose"][2] == pytest.approx(1.2, abs=1e-9)


# ---------------------------------------------------------------------------
# Local map against a brute-force reference
# ---------------------------------------------------------------------------


def _reference_map(env, x, y):
    """Cell by cell, straight from the definition (positive-area overlap or outside)."""
    n, res = env.map_size, env.map_resolution
    c = n // 2
    w, h = env.world_size
    out = np.zeros((n, n), dtype=np.float32)
    for i in range(n):
        for j in range(n):
            cx, cy = x + (j - c) * res, y - (i - c) * res
            x0, x1, y0, y1 = cx - res / 2, cx + res / 2, cy - res / 2, cy + res / 2
            hit = x0 < 0 or y0 < 0 or x1 > w or y1 > h
            for o in env.scenario.obstacles:
                if hasattr(o, "radius"):
                    px, py = min(max(o.cx, x0), x1), min(max(o.cy, y0), y1)
                    hit |= (px - o.cx) ** 2 + (py - o.cy) ** 2 < o.radius**2
                else:
                    bx0, by0, bx1, by1 = o.bounds
                    hit |= x0 < bx1 and x1 > bx0 and y0 < by1 and y1 > by0
            out[i, j] = float(hit)
    return out


@pytest.mark.parametrize("size, res", [(11, 0.25), (15, 0.2), (7, 0.5)])
def test_local_map_matches_brute_force(size, res):
    env = RobotNavEnv(scenario="obstacles", map_size=size, map_resolution=res)
    rng = np.random.default_rng(size)
    for _ in range(150):
        x, y = rng.uniform(-0.5, 10.5, size=2)
        np.testing.assert_array_equal(env.local_map(x, y), _reference_map(env, x, y))


# ---------------------------------------------------------------------------
# Robot-frame observations
# ---------------------------------------------------------------------------


def test_robot_frame_goal_direction_is_relative_to_heading():
    env = RobotNavEnv(frame="robot", actions="rotate")
    obs, _ = env.reset(options={"start": (2.0, 5.0, math.pi / 2), "goal": (7.0, 5.0)})
    # facing +y with the goal along +x: the goal is straight to the right (0 ahead, -1 left)
    assert obs[:2] == pytest.approx((0.0, -1.0), abs=1e-6)
    assert obs[2] == pytest.approx(0.5)  # the heading entry stays theta / pi
    world = RobotNavEnv(actions="rotate")
    obs, _ = world.reset(options={"start": (2.0, 5.0, math.pi / 2), "goal": (7.0, 5.0)})
    assert obs[:2] == pytest.approx((1.0, 0.0), abs=1e-6)


def test_robot_frame_map_rotates_with_the_robot():
    env = RobotNavEnv(mode="PoseAndLocalMapInline", frame="robot", actions="rotate")
    c = env.map_size // 2  # 5, cells of 0.25 m
    # 0.6 m above the bottom wall, facing +y: the wall is behind (rows below the centre);
    # ahead -0.5 m puts a cell centre at y = 0.1 (< half a cell from the wall): occupied
    obs, _ = env.reset(options={"start": (5.0, 0.6, math.pi / 2), "goal": (5.0, 8.0)})
    grid = obs[3:].reshape(env.map_size, env.map_size)
    assert grid[: c + 2].sum() == 0 and grid[c + 2 :].min() == 1.0
    # facing -x instead: the wall is now on the left (columns left of the centre)
    obs, _ = env.reset(options={"start": (5.0, 0.6, math.pi), "goal": (5.0, 8.0)})
    grid = obs[3:].reshape(env.map_size, env.map_size)
    assert grid[:, : c - 1].min() == 1.0 and grid[:, c - 1 :].sum() == 0


@pytest.mark.parametrize("mode", ["PoseAndLocalMapInline", "PoseAndLocalMap2D"])
def test_check_env_robot_frame(mode):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(
        "RobotNav-v0",
        mode=mode,
        scenario="obstacles",
        frame="robot",
        actions="rotate",
        progress_scale=10.0,
        time_penalty=0.05,
        render_mode="rgb_array",
        render_local_map=True,
    )
    check_env(env.unwrapped, skip_render_check=False)
    env.reset(seed=0)
    assert env.render().shape == (480, 480, 3)
    with pytest.raises(ValueError, match=r"frame must be one of \['world', 'robot'\]"):
        RobotNavEnv(frame="ego")


def test_creep_actions_turn_tightly_and_keep_moving():
    env = RobotNavEnv(actions="creep")
    assert env.action_space.n == 5
    env.reset(options={"start": (5.0, 5.0, 0.0), "goal": (9.0, 9.0)})
    _, _, _, _, info = env.step(3)  # 0.25 m/s, 2.5 rad/s for 0.1 s: arc of radius 0.1 m
    r, dth = 0.1, 0.25
    expected = (5.0 + r * math.sin(dth), 5.0 + r * (1 - math.cos(dth)), dth)
    assert info["pose"] == pytest.approx(expected)
    # from 0.2 m in front of a wall: the brief's arcs cannot turn away, creeping turns can
    start, goal = (0.45, 5.0, math.pi), (9.0, 5.0)
    env.reset(options={"start": start, "goal": goal})
    assert survives_exhaustive(env, start, depth=10)
