"""The statistics the sentences rest on: Wilson intervals for success rates, and the two-level
bootstrap (seeds, then tracks) of dqnlib.analysis for differences of returns, one bootstrap
for the notebook, README and report: the same returns, the same interval."""

from __future__ import annotations

import numpy as np

from dqnlib.analysis import boot_means, bootstrap_ci, estimate, iqm, wilson

from .text import esc, fmt

__all__ = ["boot_means", "bootstrap_ci", "compare", "difference", "estimate", "iqm", "n_txt",
           "rate_difference", "verdicts", "wilson"]  # fmt: skip


def n_txt(groups: list[list[float]]) -> str:
    """How many seeds and tracks per seed a set of returns holds: 'n = 3 seeds × 50 tracks'."""
    sizes = sorted({len(g) for g in groups if len(g)})
    k = sum(1 for g in groups if len(g))
    per = "/".join(map(str, sizes))
    return f"n = {k} seed{'s' if k != 1 else ''} × {per} tracks"


def difference(a: str, ga: list[list[float]], b: str, gb: list[list[float]], what: str):
    """(mean a, mean b, 95 % bootstrap CI low, high of a - b), seeds then tracks resampled."""
    ma, mb = np.mean([np.mean(g) for g in ga]), np.mean([np.mean(g) for g in gb])
    d = boot_means(ga, a + "|" + what) - boot_means(gb, b + "|" + what)
    lo, hi = np.percentile(d, [2.5, 97.5])
    return float(ma), float(mb), float(lo), float(hi)


def compare(
    a: str, ga: list[list[float]], b: str, gb: list[list[float]], what: str, unit: str = ""
) -> str:
    """One sentence comparing two sets of returns, its verb chosen by the difference's 95 % CI.

    >>> s = compare("A", [[10, 11, 12]], "B", [[0, 1, 2]], "on test tracks")
    >>> "higher" in s and "CI" in s
    True
    >>> "cannot be told apart" in compare("A", [[0, 10]], "B", [[1, 9]], "here")
    True
    """
    ma, mb, lo, hi = difference(a, ga, b, gb, what)
    diff = f"difference {fmt(ma - mb)}{unit}, 95 % CI [{fmt(lo)}, {fmt(hi)}]"
    sizes = f"{n_txt(ga)} vs {n_txt(gb)}"
    if lo > 0 or hi < 0:
        verb = "higher" if lo > 0 else "lower"
        return f"{a} scores {verb} than {b} {what}: {fmt(ma)} vs {fmt(mb)} ({diff}; {sizes})."
    return (
        f"{a} and {b} cannot be told apart {what}: {fmt(ma)} vs {fmt(mb)} ({diff}, which "
        f"includes 0; {sizes})."
    )


def rate_difference(a: str, oa: list[str], b: str, ob: list[str], what: str):
    """(success rate a, rate b, 95 % bootstrap CI low, high of a - b) over start/goal pairs."""
    xa = np.array([o == "success" for o in oa], dtype=float)
    xb = np.array([o == "success" for o in ob], dtype=float)
    d = boot_means([xa], a + "|" + what) - boot_means([xb], b + "|" + what)
    lo, hi = np.percentile(d, [2.5, 97.5])
    return float(xa.mean()), float(xb.mean()), float(lo), float(hi)


def verdicts(head: str, rows: list[list[str]], describe, tie: str = "not told apart") -> str:
    """'<head>: k of n differences have a 95 % interval that excludes zero: <each such row>',
    for a comparison table whose last column is the verdict (``tie`` where the CI holds 0);
    ``describe`` None gives the count alone."""
    sure = [r for r in rows if r[-1] != tie]
    txt = f"{head}: {len(sure)} of {len(rows)} differences have a 95 % interval that excludes zero"
    if describe is None:
        return txt
    return txt + (": " + "; ".join(esc(describe(r)) for r in sure) if sure else "")
