"""compare's verdict: whether two cells' intervals are resolved, and the repeats they would need."""

import math

import pytest

from tactile_tune.reports.compare import verdict


@pytest.mark.parametrize(
    "a, b, want",
    [
        ((0.5, 0.1), (0.65, 0.1), "no (~3 repeats)"),
        ((0.5, 0.1), (0.75, 0.1), "yes"),
        ((0.5, math.nan), (0.5, 0.1), "n/a"),
        ((0.5, 0.1), (0.5, 0.1), "no"),
    ],
)
def test_compare_verdict(a, b, want):
    def s(m, ci):  # two repeats with std 0.02: t(0.975, 1) * 0.02 / sqrt(2) = 0.18, given as ci
        return {"n": 2, "mean": m, "std": 0.02, "ci95": ci}

    assert verdict(s(*a), s(*b)) == want
