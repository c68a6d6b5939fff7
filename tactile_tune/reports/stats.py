"""Mean, std and a 95% confidence interval over repeats, splits or runs."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats


def summarize(values) -> dict[str, float]:
    """``n``, ``mean``, ``std`` (ddof=1) and the 95% CI half-width of the mean.

    The CI uses Student's t with n-1 degrees of freedom, which is right for the
    paper's 10 repeats (the normal 1.96 would be 12% too narrow there).  With
    one value, std and CI are NaN: one repeat says nothing about spread.
    """
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    n = len(v)
    if n == 0:
        return {"n": 0, "mean": math.nan, "std": math.nan, "ci95": math.nan}
    if n == 1:
        return {"n": 1, "mean": float(v[0]), "std": math.nan, "ci95": math.nan}
    std = float(v.std(ddof=1))
    return {"n": n, "mean": float(v.mean()), "std": std, "ci95": float(stats.t.ppf(0.975, n - 1) * std / math.sqrt(n))}


def fmt_pct(x: float | None, scale: float = 100.0, signed: bool = False) -> str:
    """``80.1`` (``+2.3`` when ``signed``): a fraction in percent, one decimal; ``—`` when missing.

    Every cell below builds on it, so all tables round the same way.
    """
    if x is None:
        return "—"
    return f"{x * scale:+.1f}" if signed else f"{x * scale:.1f}"


def fmt_cell(s: dict[str, float], scale: float = 100.0, spread: bool = True) -> str:
    """``80.1 ± 1.2 [78.9, 81.3]`` in percent: mean ± std [95% CI]; ``80.1 [78.9, 81.3]``
    without ``spread`` (``compare``'s narrow column).  One value has no CI: ``80.1 (n=1)``."""
    if s["n"] == 0:
        return "—"
    if s["n"] < 2:
        return f"{fmt_pct(s['mean'], scale)} (n=1)"
    m, sd, ci = (s[k] * scale for k in ("mean", "std", "ci95"))
    return f"{m:.1f}{f' ± {sd:.1f}' if spread else ''} [{m - ci:.1f}, {m + ci:.1f}]"


def fmt_short(s: dict[str, float], scale: float = 100.0, signed: bool = False, mark_single: bool = True) -> str:
    """``80.1 ±1.2`` (the CI half-width), for narrow tables and sentences.

    One value reads ``80.1 (n=1)``, or a bare ``80.1`` without ``mark_single`` (a finding's
    cell, whose verdict already says that one repeat resolves nothing).
    """
    if s["n"] == 0:
        return "—"
    mean = fmt_pct(s["mean"], scale, signed)
    if s["n"] < 2:
        return f"{mean} (n=1)" if mark_single else mean
    return f"{mean} ±{fmt_pct(s['ci95'], scale)}"
