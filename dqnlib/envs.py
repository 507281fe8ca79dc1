"""Build an env from the plain dict saved in a run's config.json.

``{"name": "carracing", ...}`` -> :func:`dqnlib.carracing.make_carracing` with the other keys;
``{"name": "robotnav", ...}`` -> ``gymnasium.make("RobotNav-v0", ...)``; any other name is a
Gymnasium id, e.g. ``{"name": "CartPole-v1"}``.

>>> make_env({"name": "CartPole-v1"}).spec.id
'CartPole-v1'
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym


def make_env(env_config: dict[str, Any], **overrides: Any) -> gym.Env:
    """The env an ``env_config`` dict describes, with optional keyword overrides."""
    cfg = {**env_config, **overrides}
    name = cfg.pop("name", None)
    if not name:
        raise ValueError(f"env config {env_config!r} has no 'name'")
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
