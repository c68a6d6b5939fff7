"""The papers' own numbers as the report shows them (Bäuml & Tulbure, ICRA 2019, Table II and IV-D)."""

from tactile_tune.reports import paper


def test_table_two_is_whole():
    t = paper.NSHOT_TABLE_II
    assert set(t) == {"hard", "easy", "mean"}
    for task in t.values():
        assert set(task) == {"OL-mean", "NK"}
        for method in task.values():
            assert set(method) == {1, 5, 10}
    assert t["hard"]["NK"][1] == (26.3, 4.3) and t["easy"]["NK"][1] == (43.7, 4.3)
    assert t["mean"]["OL-mean"][10] == (90.3, 1.3)


def test_table_two_mean_row_is_table_one():
    for method in ("OL-mean", "NK"):
        assert tuple(paper.NSHOT_TABLE_II["mean"][method][n][0] for n in (1, 5, 10)) == paper.NSHOT_TABLE_I[method]


def test_the_efficiency_factors():
    assert (paper.NSHOT_EFFICIENCY_1SHOT, paper.NSHOT_EFFICIENCY_90, paper.NSHOT_EFFICIENCY_MAX_N) == (15, 5, 80)
