"""Argument checks shared by every module: one rule and one error text per kind of value.

Each check returns the value converted to its plain Python type, or raises ``ValueError`` with
one line that names the value and what is allowed. Booleans are never numbers here (Python
counts ``True`` as the integer 1; a config does not), and numpy scalars pass as their Python
kind.

>>> check_int("batch_size", 32, lo=1)
32
>>> check_int("batch_size", True, lo=1)
Traceback (most recent call last):
...
ValueError: batch_size=True is not allowed: must be an integer >= 1
>>> check_real("gamma", 0.99, lo=0, hi=1)
0.99
>>> check_choice("method", "ddqn", ["dqn", "double"])
Traceback (most recent call last):
...
ValueError: unknown method 'ddqn'; valid: ['dqn', 'double']
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable
from typing import Any

__all__ = ["is_int", "is_real", "check_int", "check_real", "check_bool", "check_choice"]


def is_int(v: Any) -> bool:
    """An integer (Python or numpy), not a bool."""
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def is_real(v: Any) -> bool:
    """A finite real number (Python or numpy), not a bool."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)


def _bounds(lo: Any, hi: Any) -> str:
    if lo is not None and hi is not None:
        return f" in [{lo}, {hi}]"
    if lo is not None:
        return f" >= {lo}"
    if hi is not None:
        return f" <= {hi}"
    return ""


def _prefix(where: str | None) -> str:
    return f"{where}: " if where else ""


def check_int(
    name: str,
    value: Any,
    lo: int | None = None,
    hi: int | None = None,
    *,
    where: str | None = None,
    allow_none: bool = False,
) -> int | None:
    """``value`` as an int in ``[lo, hi]`` (either bound optional); None passes if allowed."""
    if value is None and allow_none:
        return None
    if not (is_int(value) and (lo is None or value >= lo) and (hi is None or value <= hi)):
        none = " or None" if allow_none else ""
        raise ValueError(
            f"{_prefix(where)}{name}={value!r} is not allowed: "
            f"must be an integer{_bounds(lo, hi)}{none}"
        )
    return int(value)


def check_real(
    name: str,
    value: Any,
    lo: float | None = None,
    hi: float | None = None,
    *,
    where: str | None = None,
    allow_none: bool = False,
) -> float | None:
    """``value`` as a finite float in ``[lo, hi]`` (either bound optional)."""
    if value is None and allow_none:
        return None
    if not (is_real(value) and (lo is None or value >= lo) and (hi is None or value <= hi)):
        none = " or None" if allow_none else ""
        raise ValueError(
            f"{_prefix(where)}{name}={value!r} is not allowed: "
            f"must be a finite number{_bounds(lo, hi)}{none}"
        )
    return float(value)


def check_bool(name: str, value: Any, *, where: str | None = None) -> bool:
    """``value`` as a bool: only True or False (numpy's included), never 0 or 1."""
    import numpy as np

    if not isinstance(value, bool | np.bool_):
        raise ValueError(
            f"{_prefix(where)}{name}={value!r} is not allowed: must be a boolean (true or false)"
        )
    return bool(value)


def check_choice(name: str, value: Any, allowed: Iterable[Any], *, where: str | None = None) -> Any:
    """``value`` if it is one of ``allowed``."""
    allowed = list(allowed)
    if value not in allowed:
        raise ValueError(f"{_prefix(where)}unknown {name} {value!r}; valid: {allowed}")
    return value
