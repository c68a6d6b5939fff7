"""reports/glove.py's build() from a recorded store (tests/recorded_store.py), no Ray and no
training: every number in its tables is recomputed here from the store's runs."""

import shutil

import numpy as np
import pytest

from tactile_tune.reports import glove
from tactile_tune.reports.document import banner, to_markdown
from tactile_tune.reports.record import open_sweep
from tactile_tune.reports.stats import summarize
from tests.recorded_store import copy_of, glove_store, metric_values

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """Three sweeps of two repeats, two epochs each: the frames study, before/after, and lr."""
    d = tmp_path_factory.mktemp("glove-report") / "store"
    return glove_store(
        d,
        {"nf": ("nframes", ["1", "2"]), "opt": ("optimized", ["before", "after"]), "lr": ("lr", ["0.1", "0.01"])},
    )


@pytest.fixture(scope="module")
def built(store, tmp_path_factory):
    """``built(sweep)``: (report, its tables by name, its folder); each sweep built once (the
    plots are the slow part)."""
    done = {}

    def build(sweep):
        if sweep not in done:
            out = tmp_path_factory.mktemp(f"report-{sweep}")
            with open_sweep(store.uri, sweep) as rec:
                report, _ = glove.build(rec, out)
            done[sweep] = report, {t.name: t for t in report.tables()}, out
        return done[sweep]

    return build


def test_the_study_table_is_the_mean_std_and_interval_over_repeats(store, built):
    report, tables, out = built("nf")
    assert report.title == "Glove grid: sweep nf (smoke profile)"
    rows = tables["study_nframes"].data
    assert [(r["value"], r["epoch"], r["n"]) for r in rows] == [("1", 2, 2), ("2", 2, 2)]
    for m in ("test_top1", "test_cluster_top3", "val_top1"):
        truth = metric_values(store, "nf", m)
        for r in rows:
            s = summarize(truth[r["value"]])
            assert r[f"{m}_mean"] == pytest.approx(np.mean(truth[r["value"]]))
            assert r[f"{m}_std"] == pytest.approx(np.std(truth[r["value"]], ddof=1))
            assert r[f"{m}_ci95"] == pytest.approx(s["ci95"])
            assert s["ci95"] == pytest.approx(12.7062 * s["std"] / np.sqrt(2), rel=1e-4)  # t(0.975, 1)
    # The appendix holds every metric of every configuration.
    assert [(r["study"], r["value"]) for r in tables["glove_grid"].data] == [("nframes", "1"), ("nframes", "2")]


def test_random_against_cluster_frames_is_paired_per_repeat(store, built):
    _, tables, out = built("nf")
    random, cluster = metric_values(store, "nf", "test_top1"), metric_values(store, "nf", "test_cluster_top1")
    for r in tables["random_vs_cluster"].data:
        n = str(r["n_frames"])
        diffs = np.subtract(cluster[n], random[n])  # repeat by repeat
        assert r["diff_mean"] == pytest.approx(diffs.mean())
        assert r["diff_std"] == pytest.approx(diffs.std(ddof=1))  # the spread of the pairs, not of each side
        assert r["random_mean"] == pytest.approx(np.mean(random[n]))


def test_the_best_configuration_sums_its_repeats_confusions(store, built):
    report, tables, out = built("nf")
    val = metric_values(store, "nf", "val_top1")
    best = max(val, key=lambda v: np.mean(val[v]))
    (section,) = [s for s in report.sections if s.title.startswith("Best configuration")]
    assert section.title == f"Best configuration: nframes = {best}"  # chosen on validation
    per_class = tables["best_per_class"].data
    assert len(per_class) == 27 and all(r["n"] == 2 for r in per_class)
    means = [r["mean"] for r in per_class]
    assert means == sorted(means, reverse=True)  # hardest last
    images = {p.name: p.read_bytes()[:8] for p in (out / "images").iterdir()}
    assert {"study_nframes.png", "random_vs_cluster.png", "best_confusion.png", "learning_curves.png"} <= set(images)
    assert set(images.values()) == {PNG}


def test_the_learning_curves_end_with_the_last_epochs_paired_change(store, built):
    _, tables, out = built("lr")
    kids = store.client.search_runs([store.exp_id], f"tags.`mlflow.parentRunId` = '{store.parents['lr']}'")
    for r in tables["learning_curves"].data:
        runs = [k for k in kids if k.data.params["value"] == r["value"]]
        hist = [{h.step: h.value for h in store.client.get_metric_history(k.info.run_id, "val_top1")} for k in runs]
        assert r["epochs"] == 2 and r["n"] == 2
        assert r["val_top1_epoch1"] == pytest.approx(np.mean([h[1] for h in hist]))
        assert r["last_gain_mean"] == pytest.approx(np.mean([h[2] - h[1] for h in hist]))


def test_table_1_puts_the_papers_numbers_beside_ours(store, built):
    report, tables, out = built("opt")
    rows = {r[0]: r for r in tables["table1"].rows}
    assert set(rows) == {"before", "after"}
    assert rows["before"][3].endswith(" / 76.0") and rows["after"][3].endswith(" / 80.1")
    md = to_markdown(report)
    assert "## Table 1: before vs after optimisation" in md and "Split: by recording" in md
    assert "Data: SYNTHETIC" in md


def test_a_sweep_with_nothing_finished_says_so(store, tmp_path):
    work = tmp_path / "copy"
    shutil.copytree(store.path, work)
    copy = copy_of(store, work)
    for k in copy.client.search_runs([copy.exp_id], f"tags.`mlflow.parentRunId` = '{copy.parents['lr']}'"):
        copy.client.update_run(k.info.run_id, "RUNNING")  # as a sweep stopped mid-way leaves them
    with open_sweep(copy.uri, "lr") as rec:
        report, rows = glove.build(rec, tmp_path / "out")
    assert [s.title for s in report.sections] == ["No results yet"] and rows == []


def test_a_real_data_file_is_named_where_synthetic_data_is_flagged(store, tmp_path):
    shutil.copytree(store.path, tmp_path / "copy")
    copy = copy_of(store, tmp_path / "copy")
    copy.client.set_tag(copy.parents["lr"], "tactile_tune.data", "metadata.mat")  # as --data metadata.mat tags it
    with open_sweep(copy.uri, "lr") as rec:
        lines = banner(rec, "Each cell: ...")
    assert lines[0] == "Data: metadata.mat (the real data file this sweep was run on)."
    assert not any("SYNTHETIC" in line for line in lines)
    with open_sweep(store.uri, "lr") as rec:
        assert banner(rec, "")[0].startswith("Data: SYNTHETIC")
