"""The findings rule, calibrated by simulation: Holm-corrected t-tests (paired where two cells share
repeats, Welch's otherwise) keep the family-wise false-resolution rate at 5% and reach 80% power at
the repeats ``repeats_for_power`` names.  The same checks run against the rules it replaced (non-
overlap of 95% intervals; unpaired tests where pairs exist; no correction) and must fail for them,
so the tests would catch a swap back.

Model of a study: k values, each repeat r shares a seed effect s_r across the values (sd tau) and
has its own noise (sd sigma), tau^2 + sigma^2 = 1: one "seed sd".  Unpaired studies share nothing.
The comparisons are value 0 (the claimed best) against each other value: a family of k - 1.
"""

import functools

import numpy as np
import pytest
from scipy import stats as sps

from tactile_tune.reports.stats import ALPHA, holm, repeats_for_power, resolved, t_tests

SIMS = 4000
SHARED = 0.8  # tau^2: the share of a cell's variance that is the seed's (issue 27's bf16 pair: ~0.99)
EFFECT = 1.5  # seed sds


def _study(rng, sims: int, k: int, reps: int, paired: bool, best: float = 0.0) -> np.ndarray:
    """(sims, k, reps) accuracies; value 0 is ``best`` seed sds above the others."""
    tau = np.sqrt(SHARED) if paired else 0.0
    seed = tau * rng.standard_normal((sims, 1, reps))
    y = seed + np.sqrt(1 - tau**2) * rng.standard_normal((sims, k, reps))
    y[:, 0] += best
    return y


def _split(y):
    """value 0 against each other value: (sims, k-1, reps) pairs of arrays."""
    return np.broadcast_to(y[:, :1], y[:, 1:].shape), y[:, 1:]


rule = resolved  # the tool's: findings, nshot and compare decide through it


def unpaired_rule(a, b, paired):  # Welch's test even where the cells share repeats
    return holm(t_tests(a, b, False, interval=False)[3])


def uncorrected_rule(a, b, paired):  # each comparison at 0.05 on its own
    return t_tests(a, b, paired, interval=False)[3] <= ALPHA


def nonoverlap_rule(a, b, paired):  # the old rule: the two 95% t-intervals apart
    n = a.shape[-1]
    half = lambda x: sps.t.ppf(0.975, n - 1) * x.std(-1, ddof=1) / np.sqrt(n)  # noqa: E731
    return np.abs(a.mean(-1) - b.mean(-1)) > half(a) + half(b)


@functools.cache
def null_rates(*decide, seed=0) -> tuple[dict, ...]:
    """Family-wise false-resolution rate per (paired, k, repeats), no true difference anywhere: one
    dict per rule, all from the same simulated studies (simulated once per test session)."""
    rng = np.random.default_rng(seed)
    out = tuple({} for _ in decide)
    for paired in (True, False):
        for k in range(2, 9):
            for reps in range(3, 11):
                a, b = _split(_study(rng, SIMS, k, reps, paired))
                for rates, d in zip(out, decide):
                    rates[(paired, k, reps)] = d(a, b, paired).any(-1).mean()
    return out


def powers(decide, seed=1) -> dict:
    """Per (paired, k): the share of studies that resolve value 0 against value 1 when value 0 is
    1.5 seed sds better, at the repeats the tool names for that family."""
    rng = np.random.default_rng(seed)
    out = {}
    for paired in (True, False):
        sd = np.sqrt(2 * (1 - SHARED)) if paired else 1.0  # of the paired differences / of one cell
        for k in range(2, 9):
            reps = repeats_for_power(EFFECT, sd, paired, family=k - 1)
            a, b = _split(_study(rng, SIMS, k, reps, paired, best=EFFECT))
            out[(paired, k, reps)] = decide(a, b, paired)[:, 0].mean()
    return out


# Where a family is one comparison the t-test's rate is exactly 5% in expectation, so a simulated
# rate scatters around it: 3 Monte Carlo standard errors of slack there, none over the pool.
SLACK = 3 * np.sqrt(ALPHA * (1 - ALPHA) / SIMS)


def test_no_true_difference_resolves_at_most_5_percent_of_studies():
    rates = null_rates(rule, uncorrected_rule)[0]
    assert max(rates.values()) <= ALPHA + SLACK, max(rates.items(), key=lambda kv: kv[1])
    assert np.mean(list(rates.values())) <= ALPHA


def test_a_difference_of_1_5_seed_sds_is_resolved_at_the_repeats_named():
    got = powers(rule)
    assert min(got.values()) >= 0.80, min(got.items(), key=lambda kv: kv[1])
    # pairing is what makes the paired counts small: the same power from fewer repeats
    assert all(n_p < n_u for (p, k, n_p) in got if p for (u, k2, n_u) in got if not u and k2 == k)


@pytest.mark.parametrize("old", [nonoverlap_rule, unpaired_rule])
def test_the_replaced_rules_lose_the_power(old):
    assert min(powers(old).values()) < 0.80


def test_no_correction_breaks_the_family_wise_rate():
    rates = null_rates(rule, uncorrected_rule)[1]
    assert max(rates.values()) > ALPHA + SLACK
