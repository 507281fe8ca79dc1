"""Run names: the one place a run's directory name is made or taken apart.

A run is named by its settings, never by a counter, so a rerun finds its directory::

    [<prefix>-]<method>-<mode>-s<seed>

``prefix`` is an extra group's name (``randomized``, ``40k``) or a study's
``<factor>=<value>`` (``lr_decay=2e-5``; a value may hold a ``-``), ``method`` one of the
presets (a single word), ``mode`` a word of the spec. Each part that becomes a path component is
checked: no path separator, no ``..``, never empty, and method and mode free of ``-`` so that a
name parses back to its parts.

>>> name = RunName("double", "continuous", 2, prefix="lr_decay=2e-5")
>>> name.format()
'lr_decay=2e-5-double-continuous-s2'
>>> RunName.parse("lr_decay=2e-5-double-continuous-s2") == name
True
>>> RunName.parse("dueling-discrete-s0").group
'dueling-discrete'
>>> check_component("mode", "../escaped")  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
ValueError: mode='../escaped' is not allowed: a name part may not be empty, hold a path ...
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

__all__ = ["RunName", "check_component", "check_word", "eval_file", "seed_group"]

_SEED = re.compile(r"^(?P<group>.+)-s(?P<seed>\d+)$")


def check_component(what: str, value: str) -> str:
    """``value`` if it can be one path component: a non-empty string with no separator, not
    ``.`` or ``..`` and no NUL."""
    bad = (
        not isinstance(value, str)
        or value in ("", ".", "..")
        or "/" in value
        or (os.sep in value)
        or (os.altsep is not None and os.altsep in value)
        or "\0" in value
    )
    if bad:
        raise ValueError(
            f"{what}={value!r} is not allowed: a name part may not be empty, hold a path "
            "separator or be '..'"
        )
    return value


def check_word(what: str, value: str) -> str:
    """``value`` if it is a path component without ``-`` (a method or a mode name)."""
    check_component(what, value)
    if "-" in value:
        raise ValueError(
            f"{what}={value!r} is not allowed: it may not hold '-', which separates the parts "
            "of a run name"
        )
    return value


def eval_file(episodes: int) -> str:
    """The file an evaluation of ``episodes`` episodes in all is saved to, inside its run dir:
    ``eval.json`` for the brief's 10 scenarios (CarRacing: 5 tracks per colour kind), else
    ``eval_<episodes>.json``. The CLI and the campaign both name evaluations by this rule.

    >>> eval_file(10), eval_file(100), eval_file(2 * 50)
    ('eval.json', 'eval_100.json', 'eval_100.json')
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes={episodes!r} is not allowed: must be an integer >= 1")
    return "eval.json" if episodes == 10 else f"eval_{episodes}.json"


def seed_group(name: str) -> tuple[str, int | None]:
    """A run name split into its name without the seed and the seed (None where it has none).

    >>> seed_group("40k-double_dueling-empty_pose-s1")
    ('40k-double_dueling-empty_pose', 1)
    >>> seed_group("ddqn_discrete_randomized")
    ('ddqn_discrete_randomized', None)
    """
    m = _SEED.match(name)
    if m is None:
        return name, None
    return m["group"], int(m["seed"])


@dataclass(frozen=True)
class RunName:
    """The parts of a run's name; ``format()`` makes it, ``parse()`` takes it apart."""

    method: str
    mode: str
    seed: int
    prefix: str = ""

    def __post_init__(self) -> None:
        check_word("method", self.method)
        check_word("mode", self.mode)
        if self.prefix:
            check_component("prefix", self.prefix)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed={self.seed!r} is not allowed: must be an integer >= 0")

    @property
    def group(self) -> str:
        """The name without its seed: the runs that differ only by seed share it."""
        cell = f"{self.method}-{self.mode}"
        return f"{self.prefix}-{cell}" if self.prefix else cell

    def format(self) -> str:
        return f"{self.group}-s{self.seed}"

    def __str__(self) -> str:
        return self.format()

    @classmethod
    def parse(cls, name: str) -> RunName:
        """The parts of ``name``; a ValueError naming it if it is not a run name."""
        group, seed = seed_group(name)
        parts = group.rsplit("-", 2)
        if seed is None or len(parts) < 2 or not all(parts):
            raise ValueError(
                f"{name!r} is not a run name: expected [<prefix>-]<method>-<mode>-s<seed>"
            )
        if len(parts) == 2:
            return cls(parts[0], parts[1], seed)
        return cls(parts[1], parts[2], seed, prefix=parts[0])
