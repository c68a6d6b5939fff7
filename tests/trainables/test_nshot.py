"""The nshot trainable's draws: fixed for a seed, nested across shot counts, support never in the query."""

import numpy as np

from tactile_tune.trainables.nshot import run_draws, support_query


def test_draws_are_deterministic_and_support_never_in_query():
    y = np.repeat(np.arange(6), 100)
    d1, d2 = run_draws(y, 0, 3, 4), run_draws(y, 0, 3, 4)
    assert all(np.array_equal(a, b) for r1, r2 in zip(d1, d2) for a, b in zip(r1, r2))
    s, sy, q, qy = support_query(d1[0], 5)
    assert len(s) == 30 and len(q) == 6 * 95
    assert not set(s) & set(q)
    assert (y[s] == sy).all() and (y[q] == qy).all()
    s1 = support_query(d1[0], 1)[0]
    assert set(s1) <= set(s)  # nested across n: the same draw for every shot count
