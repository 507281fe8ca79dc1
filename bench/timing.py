"""Wall time per part of a training loop, measured by wrapping the methods that do each part."""

from __future__ import annotations

import time


def time_calls(spent: dict[str, float], cls: type, name: str, key: str) -> None:
    """Wrap ``cls.name`` so that each call's wall time is added to ``spent[key]``."""
    f = getattr(cls, name)

    def wrapper(*a, **k):
        t = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            spent[key] += time.perf_counter() - t

    setattr(cls, name, wrapper)
