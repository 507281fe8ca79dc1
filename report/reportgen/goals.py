"""The goals and recipes of goals.toml, read once: the report's targets as data.

>>> GOAL900["static"], RN_GOALS[("empty", "PoseOnly")]
(900.0, 0.99)
>>> ADOPTED["randomized"]["campaign"] == CAMPAIGNS["rgb"]
True
"""

from __future__ import annotations

from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

_DATA = tomllib.loads(Path(__file__).with_name("goals.toml").read_text())
_CAR, _RN = _DATA["carracing"], _DATA["robotnav"]

WINDOW: int = _CAR["window"]
"""The brief's rolling mean: over this many training episodes."""
GOAL: float = _CAR["goal"]
"""The brief's bar for that mean."""
GOAL900: dict[str, float] = _CAR["goal900"]
"""Colour kind of the test tracks -> the 900 goal's mean over 100 unseen tracks."""
CAMPAIGNS: dict[str, str] = _CAR["campaigns"]
"""Role -> campaign (its spec's stem under experiments/): recipe, levers, rgb, study."""
FILES: dict[str, str] = _CAR["files"]
"""Experiments' outputs under results/carracing/, by what they hold."""
ADOPTED: dict[str, dict[str, str]] = _CAR["adopted"]
"""Colour kind -> the recipe adopted for its 900 goal (goals.toml says what each key holds)."""
RN_GOALS: dict[tuple[str, str], float] = {(g["scenario"], g["mode"]): g["success"]
                                          for g in _RN["goal"]}  # fmt: skip
"""(scenario, observation mode) -> Part II's success goal on held-out pairs."""
RN_GROUPS: dict[str, str] = _RN["groups"]
"""Part II campaign -> its role ('main' or 'lever')."""
