"""Build an env from the plain dict saved in a run's config.json.

``{"name": "carracing", ...}`` -> :func:`dqnlib.carracing.make_carracing` with the other keys;
``{"name": "robotnav", ...}`` -> ``gymnasium.make("RobotNav-v0", ...)``; any other name is a
Gymnasium id, e.g. ``{"name": "CartPole-v1"}``. A name comes from a file (config.json), so only
those two and ids already in Gymnasium's registry are accepted: never Gymnasium's
``module:EnvId`` form, which imports ``module`` (code) before making the env.

>>> make_env({"name": "CartPole-v1"}).spec.id
'CartPole-v1'
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

PROJECT_ENVS = ("carracing", "robotnav")
"""The env names of this project; any other name must be a registered Gymnasium id."""


def check_env_name(name: Any) -> str:
    """``name`` if it is a project env name or an id already in Gymnasium's registry.

    >>> check_env_name("CartPole-v1")
    'CartPole-v1'
    >>> check_env_name("os:CartPole-v1")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
        ...
    ValueError: env name 'os:CartPole-v1' is not allowed: the 'module:EnvId' form imports code; ...
    """
    allowed = "use 'carracing', 'robotnav' or a registered Gymnasium id such as 'CartPole-v1'"
    if not isinstance(name, str) or not name:
        raise ValueError(f"env name {name!r} is not allowed: {allowed}")
    if name in PROJECT_ENVS:
        return name
    if ":" in name:
        raise ValueError(
            f"env name {name!r} is not allowed: the 'module:EnvId' form imports code; {allowed}"
        )
    if name not in gym.registry:
        raise ValueError(f"unknown env {name!r}: {allowed}")
    return name


def make_env(env_config: dict[str, Any], **overrides: Any) -> gym.Env:
    """The env an ``env_config`` dict describes, with optional keyword overrides."""
    if not isinstance(env_config, dict):
        raise ValueError(f"env config {env_config!r} must be a dict with a 'name'")
    cfg = {**env_config, **overrides}
    name = cfg.pop("name", None)
    if not name:
        raise ValueError(f"env config {env_config!r} has no 'name'")
    check_env_name(name)
    if name == "carracing":
        from .carracing import make_carracing

        return make_carracing(**cfg)
    if name == "robotnav":
        import robotnav_env  # noqa: F401  (registers RobotNav-v0)

        return gym.make("RobotNav-v0", **cfg)
    try:
        return gym.make(name, **cfg)
    except gym.error.Error as e:
        raise ValueError(
            f"unknown env {name!r}: use 'carracing', 'robotnav' or a Gymnasium id ({e})"
        ) from e


def check_spaces(env: Any, env_config: dict[str, Any]) -> None:
    """The CLI's Q-nets take array observations and discrete actions: say so before training."""
    settings = ", ".join(f"{k}={v!r}" for k, v in env_config.items() if k != "name")
    which = f"env {env_config.get('name')!r}" + (f" with {settings}" if settings else "")
    if not isinstance(env.observation_space, gym.spaces.Box):
        hint = (
            " (use mode=PoseOnly or mode=PoseAndLocalMapInline)"
            if env_config.get("name") == "robotnav"
            else ""
        )
        raise ValueError(
            f"{which} has {type(env.observation_space).__name__} observations; the CLI's "
            f"Q-nets take arrays (a Box space){hint}"
        )
    if not isinstance(env.action_space, gym.spaces.Discrete):
        raise ValueError(
            f"{which} has {type(env.action_space).__name__} actions; DQN needs Discrete ones"
        )


def env_spaces(env_config: dict[str, Any]) -> tuple[tuple[int, ...], int]:
    """(observation shape, number of actions) of the env ``env_config`` describes, built once
    and closed; check_spaces' errors for spaces the Q-nets cannot take."""
    env = make_env(env_config)
    try:
        check_spaces(env, env_config)
        return tuple(env.observation_space.shape), int(env.action_space.n)
    finally:
        env.close()
