"""Robot navigation env (pymunk): a differential-drive robot driving to a goal.

Importing this package registers ``"RobotNav-v0"`` with Gymnasium (TimeLimit of
``MAX_EPISODE_STEPS`` = 500 steps). It opens no display and does not import OpenCV.

>>> import gymnasium as gym
>>> import robotnav_env
>>> env = gym.make("RobotNav-v0", scenario="obstacles")
>>> env.spec.max_episode_steps
500
>>> env.observation_space.shape, int(env.action_space.n)
((3,), 3)
"""

import gymnasium as _gym

from .env import (
    ACTION_SETS,
    CLEARANCE_MARGIN,
    COLLISION_REWARD,
    CREEP_ACTIONS,
    DEFAULT_ACTIONS,
    DISTANCE_SCALE,
    DT,
    GOAL_RADIUS,
    GOAL_REWARD,
    MAX_EPISODE_STEPS,
    MAX_WHEEL_SPEED,
    MIN_START_GOAL_DISTANCE,
    PHYSICS_SUBSTEPS,
    ROBOT_RADIUS,
    ROTATE_ACTIONS,
    WHEEL_BASE,
    Modes,
    RobotNavEnv,
    wheel_speeds,
)
from .layouts import (
    LAYOUT_SETS,
    MIN_PASSAGE,
    TEST_LAYOUTS,
    TRAIN_LAYOUTS,
    VALIDATION_LAYOUTS,
    generate_layout,
)
from .scenarios import (
    SCENARIOS,
    Box,
    Circle,
    Scenario,
    as_obstacle,
    clearance,
    get_scenario,
    list_scenarios,
)

ENV_ID = "RobotNav-v0"

if ENV_ID not in _gym.registry:
    _gym.register(
        id=ENV_ID,
        entry_point="robotnav_env.env:RobotNavEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )

__all__ = [
    "ACTION_SETS",
    "CLEARANCE_MARGIN",
    "COLLISION_REWARD",
    "CREEP_ACTIONS",
    "DEFAULT_ACTIONS",
    "DISTANCE_SCALE",
    "DT",
    "ENV_ID",
    "GOAL_RADIUS",
    "GOAL_REWARD",
    "LAYOUT_SETS",
    "MAX_EPISODE_STEPS",
    "MAX_WHEEL_SPEED",
    "MIN_PASSAGE",
    "MIN_START_GOAL_DISTANCE",
    "PHYSICS_SUBSTEPS",
    "ROBOT_RADIUS",
    "ROTATE_ACTIONS",
    "SCENARIOS",
    "TEST_LAYOUTS",
    "TRAIN_LAYOUTS",
    "VALIDATION_LAYOUTS",
    "WHEEL_BASE",
    "Box",
    "Circle",
    "Modes",
    "RobotNavEnv",
    "Scenario",
    "as_obstacle",
    "clearance",
    "generate_layout",
    "get_scenario",
    "list_scenarios",
    "wheel_speeds",
]
