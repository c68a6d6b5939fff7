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


def test_the_papers_resnet18_row_stands_beside_both_readings():
    assert paper.glove_table_2("resnet18_3x3") == paper.glove_table_2("resnet18") == paper.GLOVE_TABLE_2["resnet18"]
    assert paper.glove_table_2("resnet50_3x3") is None  # no paper number is credited to that network
    assert paper.glove_table_3("resnet18_3x3", 30) == paper.glove_table_3("resnet18", 30) == 63.309
    assert paper.glove_table_3("resnet10_v1", 200) == 80.098 and paper.glove_table_3("resnet50_3x3", 200) is None


def test_table_2_shows_resnet18_3x3_beside_the_papers_resnet18():
    from tactile_tune.reports.glove import _table_2

    def row(top1):
        return {"epoch": 6, "n": 3, "_n1": False, "_test_top1": f"{top1}", "_test_top3": "90.0"} | {
            "_test_cluster_top1": "50.0",
            "_test_cluster_top3": "91.0",
        }

    by = {
        ("arch", "resnet18", 6): row(40.0),
        ("arch", "resnet18_3x3", 6): row(45.0),
        ("arch", "resnet10_v1", 6): row(47.0),
    }
    section = _table_2(by, "by_recording")
    rows = {r[0]: r for r in section.tables[0].rows}
    assert list(rows) == ["resnet18", "resnet18_3x3", "resnet10_v1"]  # the paper's order, 3x3 after 7x7
    assert rows["resnet18_3x3"][3] == "45.0 / 77.7" and rows["resnet18"][3] == "40.0 / 77.7"
    assert any("both readings" in t for t in section.text)
