"""The glove tables: how configuration values sort, and how shared trials are read once per study."""

from tactile_tune.reports.glove_tables import value_order
from tactile_tune.search_spaces.glove_grid import plan


def test_values_sort_as_numbers_then_as_words():
    values = ["resnet18", "0.1", "1e-3", "10", None, "after"]
    assert sorted(values, key=value_order) == ["1e-3", "0.1", "10", None, "after", "resnet18"]


def test_studies_that_share_a_configuration_share_its_trials():
    from types import SimpleNamespace

    from tactile_tune.reports.glove_tables import collect

    p = plan("all", "paper", {})
    shared = {t.key: t.config["aliases"] for t in p.trials if t.config.get("aliases")}
    assert shared["glove_grid/batch_size/batch_size=64/repeat=3"] == ["dropout:0.4", "nframes:1"]
    assert shared["glove_grid/arch/arch=resnet10_v1/repeat=0"] == ["optimized:after"]
    assert not any(
        t.key.startswith(
            ("glove_grid/dropout/dropout=0.4/", "glove_grid/nframes/n_frames=1/", "glove_grid/optimized/config=after/")
        )
        for t in p.trials
    )
    studies = {"lr": 6, "epochs": 1, "batch_size": 5, "dropout": 5, "nframes": 8, "arch": 4, "optimized": 2}
    assert len(p.trials) == 10 * (sum(studies.values()) - 3)  # 3 configurations x 10 repeats run once

    # The record reads a shared run once per study that owns it, at the run's last epoch.
    run = SimpleNamespace(
        info=SimpleNamespace(status="FINISHED", run_id="r"),
        data=SimpleNamespace(
            tags={},
            params={
                "study": "batch_size",
                "value": "64",
                "epochs": "30",
                "read_at": "30",
                "aliases": "dropout:0.4,nframes:1",
            },
            metrics={
                m: 0.5
                for m in (
                    "val_top1",
                    "val_top3",
                    "val_cluster_top1",
                    "val_cluster_top3",
                    "test_top1",
                    "test_top3",
                    "test_cluster_top1",
                    "test_cluster_top3",
                )
            },
        ),
    )
    groups = collect(None, [run])
    assert set(groups) == {("batch_size", "64", 30), ("dropout", "0.4", 30), ("nframes", "1", 30)}
    assert all(g["test_top1"] == [0.5] for g in groups.values())
