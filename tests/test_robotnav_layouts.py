"""Generated RobotNav worlds (``scenario="random"``): seeding, passage width, winnable pairs,
disjoint training / validation / test layouts, and the Gymnasium API."""

from __future__ import annotations

import math
from collections import deque

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import robotnav_env
from dqnlib.robotnav_eval import held_out_env_config, search_path
from robotnav_env import (
    CLEARANCE_MARGIN,
    MIN_PASSAGE,
    ROBOT_RADIUS,
    TEST_LAYOUTS,
    TRAIN_LAYOUTS,
    VALIDATION_LAYOUTS,
    Box,
    Circle,
    Modes,
    RobotNavEnv,
    Scenario,
    clearance,
    generate_layout,
)
from robotnav_env.winnable import winnable

LAYOUT_SAMPLE = list(range(0, 60)) + list(VALIDATION_LAYOUTS) + list(TEST_LAYOUTS)


def _fresh(seed: int) -> Scenario:
    """The layout built from scratch (not from the cache)."""
    return generate_layout.__wrapped__(seed)


def _outline(o, n: int = 720) -> np.ndarray:
    """``n`` points on an obstacle's boundary, as an (n, 2) array."""
    if isinstance(o, Circle):
        t = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
        return np.stack([o.cx + o.radius * np.cos(t), o.cy + o.radius * np.sin(t)], axis=1)
    x0, y0, x1, y1 = o.bounds
    t = np.linspace(0.0, 1.0, n // 4, endpoint=False)
    sides = [
        (x0 + (x1 - x0) * t, np.full_like(t, y0)),
        (np.full_like(t, x1), y0 + (y1 - y0) * t),
        (x1 - (x1 - x0) * t, np.full_like(t, y1)),
        (np.full_like(t, x0), y1 - (y1 - y0) * t),
    ]
    return np.concatenate([np.stack(s, axis=1) for s in sides])


def _components(free: np.ndarray) -> np.ndarray:
    """4-neighbour flood fill (breadth first): -1 where blocked, else a component number."""
    ny, nx = free.shape
    lab = np.full(free.shape, -1, dtype=np.int64)
    current = 0
    for i0, j0 in zip(*np.nonzero(free), strict=True):
        if lab[i0, j0] >= 0:
            continue
        lab[i0, j0] = current
        queue = deque([(i0, j0)])
        while queue:
            i, j = queue.popleft()
            for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
                if 0 <= a < ny and 0 <= b < nx and free[a, b] and lab[a, b] < 0:
                    lab[a, b] = current
                    queue.append((a, b))
        current += 1
    return lab


def _narrow_links(sc: Scenario, grid: float = 0.05) -> int:
    """How many regions the robot can reach from each other only through a passage narrower
    than MIN_PASSAGE: the components of the free space where the robot fits at all
    (clearance > ROBOT_RADIUS) that join two components of the wide free space (clearance
    >= MIN_PASSAGE / 2, less two grid cells for the grid's own rounding)."""
    xs = (np.arange(int(sc.width / grid)) + 0.5) * grid
    ys = (np.arange(int(sc.height / grid)) + 0.5) * grid
    gx, gy = np.meshgrid(xs, ys)
    clr = clearance(sc, gx, gy)
    robot = _components(clr > ROBOT_RADIUS + 0.005)
    wide = _components(clr >= MIN_PASSAGE / 2 - 2 * grid)
    links = 0
    for k in range(robot.max() + 1):
        inside = np.unique(wide[(robot == k) & (wide >= 0)])
        links += max(len(inside) - 1, 0)
    return links


# --------------------------------------------------------------------------- seeding
def test_same_seed_same_layout():
    for seed in (0, 1, 12345, VALIDATION_LAYOUTS[0], TEST_LAYOUTS[-1]):
        assert _fresh(seed) == _fresh(seed) == generate_layout(seed)
    a = RobotNavEnv(scenario="random", random_start_goal=True)
    b = RobotNavEnv(scenario="random", random_start_goal=True)
    for seed in (3, 4, 5):
        (oa, ia), (ob, ib) = a.reset(seed=seed), b.reset(seed=seed)
        assert a.scenario == b.scenario and ia == ib
        np.testing.assert_array_equal(oa, ob)


def test_different_seeds_different_layouts():
    worlds = [generate_layout(s).obstacles for s in LAYOUT_SAMPLE]
    assert len(set(worlds)) == len(worlds)
    counts = {len(w) for w in worlds}
    assert min(counts) >= 2 and max(counts) <= 8 and len(counts) >= 4  # varied, like the brief


def test_layouts_stay_inside_and_look_like_the_briefs_world():
    for seed in LAYOUT_SAMPLE:
        sc = generate_layout(seed)
        assert (sc.width, sc.height) == (10.0, 10.0)
        kinds = {"box": 0, "circle": 0}
        for o in sc.obstacles:
            x0, y0, x1, y1 = o.bounds
            assert min(x0, y0, 10.0 - x1, 10.0 - y1) >= -1e-9
            kinds["circle" if isinstance(o, Circle) else "box"] += 1
            if isinstance(o, Circle):
                assert 0.4 <= o.radius <= 0.8
            else:
                assert 0.4 <= min(o.width, o.height) and max(o.width, o.height) <= 3.5
        assert kinds["circle"] <= 3 and kinds["box"] <= 5


# --------------------------------------------------------------------------- passage width
@pytest.mark.parametrize("seeds", [range(0, 150), range(500_000, 500_050), TEST_LAYOUTS])
def test_every_gap_is_closed_or_at_least_the_minimum_passage(seeds):
    # independent of the generator's own formulas: boundary points of one obstacle against
    # the other's distance field, and the boundary points' coordinates against the walls
    for seed in seeds:
        sc = generate_layout(seed)
        obs = sc.obstacles
        for i, a in enumerate(obs):
            pts = _outline(a)
            walls = [pts[:, 0].min(), pts[:, 1].min(), 10.0 - pts[:, 0].max(),
                     10.0 - pts[:, 1].max()]  # fmt: skip
            for g in walls:
                assert g < 1e-9 or g >= MIN_PASSAGE - 1e-9, (seed, a, walls)
            for b in obs[i + 1 :]:
                gap = float(b.distance(pts[:, 0], pts[:, 1]).min())
                gap = min(gap, float(a.distance(*_outline(b).T).min()))
                assert gap < 0.01 or gap >= MIN_PASSAGE - 1e-9, (seed, a, b, gap)


def test_no_narrow_passage_by_flood_fill():
    for seed in list(range(0, 12)) + list(TEST_LAYOUTS[:6]):
        assert _narrow_links(generate_layout(seed)) == 0, seed


def test_the_flood_fill_check_finds_a_narrow_passage():
    # two walls of boxes with a 0.6 m slot between them split the world; the robot fits
    # through the slot (0.6 > 0.5 m) but with less than the required margin
    slot = Scenario("slot", 10.0, 10.0, (Box(2.35, 5.0, 4.7, 0.5), Box(7.65, 5.0, 4.7, 0.5)))
    assert _narrow_links(slot) == 1
    wide = slot.with_obstacles((Box(2.3, 5.0, 4.6, 0.5), Box(7.7, 5.0, 4.6, 0.5)))
    assert _narrow_links(wide) == 0  # a 0.8 m slot passes


# --------------------------------------------------------------------------- start / goal
def test_default_pair_is_clear_and_winnable_on_every_layout():
    need = ROBOT_RADIUS + CLEARANCE_MARGIN
    for seed in LAYOUT_SAMPLE:
        sc = generate_layout(seed)
        assert clearance(sc, *sc.start[:2]) >= 1.0 and clearance(sc, *sc.goal) >= 1.0
        for actions in ("default", "creep"):
            env = RobotNavEnv(scenario="random", layout_seed=seed, actions=actions)
            _, info = env.reset(seed=0)  # raises if the default pair were not winnable
            assert clearance(sc, *info["pose"][:2]) >= need


def test_sampled_pairs_are_clear_and_winnable():
    env = RobotNavEnv(scenario="random", actions="creep", random_start_goal=True)
    need = ROBOT_RADIUS + CLEARANCE_MARGIN
    for seed in range(150):
        _, info = env.reset(seed=seed)
        sc, start, goal = env.scenario, info["pose"], info["goal"]
        assert sc == generate_layout(info["layout_seed"])
        assert clearance(sc, *start[:2]) >= need and clearance(sc, *goal) >= need
        assert math.hypot(goal[0] - start[0], goal[1] - start[1]) >= 3.0
        assert winnable(sc, start, goal, env.actions, env.goal_radius)[0]


def test_sampled_pairs_are_winnable_by_independent_search():
    # A* over the real env's physics (not the env's own geometric check) reaches each goal
    env = gym.make("RobotNav-v0", scenario="random", actions="creep", random_start_goal=True,
                   layouts="test")  # fmt: skip
    for seed in range(6):
        _, info = env.reset(seed=30_000 + seed)
        path = search_path(env, info["pose"], info["goal"], max_expansions=8000)
        assert path is not None, (info["layout_seed"], info["pose"], info["goal"])


# --------------------------------------------------------------------------- splits
def test_validation_and_test_layouts_never_appear_in_training():
    train, val, test = set(TRAIN_LAYOUTS), set(VALIDATION_LAYOUTS), set(TEST_LAYOUTS)
    assert not (train & val or train & test or val & test)
    assert (len(val), len(test)) == (10, 20)
    env = RobotNavEnv(scenario="random", random_start_goal=True)
    drawn = set()
    for seed in range(400):
        drawn.add(env.reset(seed=seed)[1]["layout_seed"])
    assert drawn <= train and len(drawn) > 390
    # nor does their content: no training world equals a held-out one
    held_out = {generate_layout(s).obstacles for s in val | test}
    assert not held_out & {generate_layout(s).obstacles for s in sorted(drawn)[:200]}


def test_named_sets_and_lists_draw_only_their_layouts():
    for name, pool in (("validation", VALIDATION_LAYOUTS), ("test", TEST_LAYOUTS)):
        env = RobotNavEnv(scenario="random", layouts=name, random_start_goal=True)
        seen = {env.reset(seed=s)[1]["layout_seed"] for s in range(200)}
        assert seen == set(pool)
    env = RobotNavEnv(scenario="random", layouts=[7, 9])
    assert {env.reset(seed=s)[1]["layout_seed"] for s in range(30)} == {7, 9}


def test_layout_every_and_fixed_and_forced_layouts():
    env = RobotNavEnv(scenario="random", layout_every=3, random_start_goal=True)
    seq = [env.reset(seed=s)[1]["layout_seed"] for s in range(9)]
    assert seq[0] == seq[1] == seq[2] != seq[3] == seq[4] == seq[5] != seq[6]
    env = RobotNavEnv(scenario="random", layout_seed=42, random_start_goal=True)
    assert {env.reset(seed=s)[1]["layout_seed"] for s in range(5)} == {42}
    assert env.scenario == generate_layout(42)
    _, info = env.reset(options={"layout_seed": TEST_LAYOUTS[3]})
    assert info["layout_seed"] == TEST_LAYOUTS[3] and env.scenario == generate_layout(
        TEST_LAYOUTS[3]
    )
    assert env.reset()[1]["layout_seed"] == 42  # forced for one episode only


def test_a_new_layout_rebuilds_the_physics_and_the_map():
    env = RobotNavEnv(scenario="random", mode="PoseAndLocalMapInline", random_start_goal=True)
    hits = 0
    for seed in range(20):
        env.reset(seed=seed)
        for o in env.scenario.obstacles:
            assert env.local_map(o.cx, o.cy)[env.map_size // 2, env.map_size // 2] == 1.0
            # 5 cm left of the obstacle, facing it: the next 10 cm step collides
            x = o.bounds[0] - ROBOT_RADIUS - 0.05
            if clearance(env.scenario, x, o.cy) >= ROBOT_RADIUS + 0.04:
                env.teleport((x, o.cy, 0.0))
                assert env.step(0)[4]["collision"], (seed, o)
                hits += 1
    assert hits >= 20


@pytest.mark.parametrize("mode", list(Modes))
def test_check_env_random_scenario(mode):
    env = gym.make("RobotNav-v0", mode=mode, scenario="random", random_start_goal=True,
                   render_mode="rgb_array")  # fmt: skip
    check_env(env.unwrapped, skip_render_check=False)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"scenario": "obstacles", "layout_seed": 3}, "need scenario='random'"),
        ({"scenario": "empty", "layouts": "test"}, "need scenario='random'"),
        ({"scenario": "random", "layouts": "holdout"}, "layouts must be one of"),
        ({"scenario": "random", "layouts": []}, "non-empty list of layout seeds"),
        ({"scenario": "random", "layout_seed": -1}, "layout_seed must be"),
        ({"scenario": "random", "layout_every": 0}, "layout_every must be"),
        ({"scenario": "random", "obstacles": [("circle", 5, 5, 1)]}, "obstacles cannot"),
    ],
)
def test_bad_layout_arguments_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RobotNavEnv(**kwargs)


def test_layout_seed_option_only_for_random_worlds():
    with pytest.raises(ValueError, match="unknown reset option"):
        RobotNavEnv(scenario="obstacles").reset(options={"layout_seed": 1})
    with pytest.raises(ValueError, match="layout_seed"):
        RobotNavEnv(scenario="random").reset(options={"layout_seed": 1.5})


def test_held_out_configs_use_the_validation_and_test_layouts():
    cfg = {"name": "robotnav", "scenario": "random", "layout_every": 4}
    assert held_out_env_config(cfg) == {**cfg, "random_start_goal": True,
                                        "layouts": "validation", "layout_every": 1}  # fmt: skip
    assert held_out_env_config(cfg, layouts="test")["layouts"] == "test"
    plain = {"name": "robotnav", "scenario": "obstacles"}
    assert held_out_env_config(plain) == {**plain, "random_start_goal": True}
    assert robotnav_env.LAYOUT_SETS["test"] == TEST_LAYOUTS


# --------------------------------------------------------------------------- held-out worlds test
def test_world_config_moves_a_run_to_another_world():
    from dqnlib.robotnav_worlds import world_config

    run = {"name": "robotnav", "scenario": "random", "layouts": "train", "layout_every": 1,
           "mode": "PoseAndLocalMapInline"}  # fmt: skip
    assert world_config(run) == {"name": "robotnav", "mode": "PoseAndLocalMapInline",
                                 "random_start_goal": True, "scenario": "obstacles"}  # fmt: skip
    cfg = world_config({"name": "robotnav", "scenario": "obstacles"}, TEST_LAYOUTS[0])
    assert cfg["layout_seed"] == TEST_LAYOUTS[0] and cfg["scenario"] == "random"
    env = gym.make("RobotNav-v0", **{k: v for k, v in cfg.items() if k != "name"})
    assert env.reset(seed=0)[1]["layout_seed"] == TEST_LAYOUTS[0]


def test_failure_tags_name_the_hard_cases():
    from dqnlib.robotnav_worlds import failure_tags

    brief = robotnav_env.get_scenario("obstacles")
    # the 2 m central box lies between start and goal; stopped 0.3 m in front of it
    assert failure_tags(brief, (3.0, 5.0, 0.0), (7.0, 5.0), (3.7, 5.0, 0.0)) == [
        "goal_behind_obstacle", "dead_end"]  # fmt: skip
    # between the circle at (3, 4) and the central box (0.5 m apart)
    assert "narrow_gap" in failure_tags(brief, (1.0, 1.0, 0.0), (8.5, 8.5), (3.6, 4.2, 0.0))
    empty = robotnav_env.get_scenario("empty")
    assert failure_tags(empty, (2.0, 5.0, 0.0), (8.0, 5.0), (5.0, 5.0, 0.0)) == []
    assert failure_tags(empty, (2.0, 5.0, 0.0), (5.0, 5.0), (9.6, 5.0, 0.0)) == []  # one wall


def test_layout_bootstrap_resamples_layouts():
    from dqnlib.robotnav_worlds import boot_layouts

    assert set(boot_layouts(np.ones((3, 20, 50)), n_boot=200)) == {1.0}
    even = np.zeros((3, 20, 50))
    even[:, :, :45] = 1.0  # every layout 90 %
    mixed = np.zeros((3, 20, 50))
    mixed[:, :10, :] = 1.0
    mixed[:, 10:, :40] = 1.0  # half the layouts 100 %, half 80 %: also 90 % overall
    d_even, d_mixed = boot_layouts(even), boot_layouts(mixed)
    assert np.array_equal(d_even, boot_layouts(even))  # the draws follow the data
    assert abs(d_even.mean() - 0.9) < 0.005 and abs(d_mixed.mean() - 0.9) < 0.005
    width = [np.subtract(*np.percentile(d, [97.5, 2.5])) for d in (d_even, d_mixed)]
    assert width[1] > 1.5 * width[0]  # the spread between layouts widens the interval


# --------------------------------------------------------------------------- narrow-gap style
def test_the_default_layouts_stay_fixed():
    # the committed runs were validated and tested on these worlds: they must never change
    import zlib

    def crc(seeds):
        return zlib.crc32(repr([generate_layout(s).obstacles for s in seeds]).encode())

    assert crc(TEST_LAYOUTS) == 2459709165
    assert crc(VALIDATION_LAYOUTS) == 1132228715
    assert crc(range(100)) == 2365989804


def test_narrow_style_keeps_slits_and_passages_of_the_briefs_widths():
    from robotnav_env.layouts import GAP_STYLES

    passage, slit = GAP_STYLES["narrow"]
    assert (passage, slit) == (0.7, 2 * ROBOT_RADIUS)
    with_slit = 0
    for seed in range(120):
        sc = generate_layout(seed, gaps="narrow")
        assert sc == generate_layout.__wrapped__(seed, gaps="narrow") and sc.name.endswith(
            f"narrow-{seed}")  # fmt: skip
        gaps = []
        for i, a in enumerate(sc.obstacles):
            pts = _outline(a)
            gaps += [pts[:, 0].min(), pts[:, 1].min(), 10.0 - pts[:, 0].max(),
                     10.0 - pts[:, 1].max()]  # fmt: skip
            gaps += [float(b.distance(pts[:, 0], pts[:, 1]).min()) for b in sc.obstacles[i + 1 :]]
        assert all(g <= slit + 0.01 or g >= passage - 1e-9 for g in gaps), seed
        with_slit += any(0.01 < g <= slit for g in gaps)
    assert with_slit > 60  # most layouts have a slit the robot cannot pass


def test_narrow_style_env_pairs_are_winnable():
    env = RobotNavEnv(scenario="random", layout_gaps="narrow", actions="creep",
                      random_start_goal=True)  # fmt: skip
    for seed in range(60):
        _, info = env.reset(seed=seed)
        assert env.scenario == generate_layout(info["layout_seed"], gaps="narrow")
        assert winnable(env.scenario, info["pose"], info["goal"], env.actions, 0.4)[0]
    check_env(env, skip_render_check=True)
    with pytest.raises(ValueError, match="layout_gaps must be one of"):
        RobotNavEnv(scenario="random", layout_gaps="tight")
    with pytest.raises(ValueError, match="need scenario='random'"):
        RobotNavEnv(scenario="obstacles", layout_gaps="narrow")
