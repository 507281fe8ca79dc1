"""Numbers and names as the report prints them (typst markup), and a forgiving JSON read.

>>> fmt(-1234.5), ci_txt((1.0, 0.5, 2.0), 1), pct(0.125, 1)
('−1,234', '1.0 [0.5, 2.0]', '12.5 %')
"""

from __future__ import annotations

import json
import math
from pathlib import Path


def esc(text: object) -> str:
    """Text -> typst markup that prints it literally."""
    out = str(text)
    for ch in "\\#*_@<>$`[]~":
        out = out.replace(ch, "\\" + ch)
    return out


def code(text: object) -> str:
    """Text as inline code (a backtick in it becomes a quote)."""
    return "`" + str(text).replace("`", "'") + "`"


def fmt(x: float | None, digits: int = 0) -> str:
    """A number with thousands separators and a true minus sign; a dash for none or NaN."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:,.{digits}f}".replace("-", "−")


def ci_txt(est: tuple[float, float, float], digits: int = 0) -> str:
    """An estimate (mean, low, high) as 'mean [low, high]'."""
    m, lo, hi = est
    return f"{fmt(m, digits)} [{fmt(lo, digits)}, {fmt(hi, digits)}]"


def pct(x: float, digits: int = 0) -> str:
    return f"{100 * x:.{digits}f} %"


def pct1(x: float) -> str:
    """A percentage with one decimal: Part II's goals (99 %, 95 %) need it."""
    return pct(x, 1)


def signed(x: float, digits: int = 0) -> str:
    """A number with its sign, rounded, never '-0'.

    >>> signed(-0.3), signed(2.6), signed(-1.5), signed(0.26, 1), signed(-0.04, 1)
    ('+0', '+3', '-2', '+0.3', '+0.0')
    """
    v = round(x, digits) + 0.0  # + 0.0 turns -0.0 into 0.0
    return f"{v:+.{digits}f}"


def load(path: Path):
    """The JSON in ``path``, or None where it is missing or not JSON."""
    try:
        return json.loads(path.read_text()) if path.is_file() else None
    except json.JSONDecodeError:
        return None
