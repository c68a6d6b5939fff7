"""``tactile-tune run nshot --profile smoke --methods all`` end to end, with the record checked: the
session's shared nshot record (tests/e2e/conftest.py)."""

import csv

import mlflow
import mlflow.models
import mlflow.pytorch
import numpy as np
import pytest
import torch
from mlflow.tracking import MlflowClient
from scipy import stats

from tactile_tune.methods.registry import method_names
from tactile_tune.reports.nshot import l2_pick_resolved


def test_nshot_smoke_all_methods(nshot_record, tmp_path):
    # The session's record (tests/e2e/conftest.py): the default study `all`, the transfer
    # study's 2 splits and the efficiency study's 1; the run's exit code is checked there.
    assert "3 of 3 trials finished" in nshot_record.outputs["nshot"]

    client = MlflowClient(nshot_record.uri)
    mlflow.set_tracking_uri(nshot_record.uri)  # models:/ URIs resolve in the global store
    exp = client.get_experiment_by_name("nshot")
    runs = client.search_runs([exp.experiment_id])
    parent = next(r for r in runs if r.data.tags["tactile_tune.role"] == "sweep")
    kids = [r for r in runs if r.data.tags["tactile_tune.role"] == "trial"]
    assert parent.info.status == "FINISHED" and parent.data.tags["tactile_tune.data"] == "synthetic"
    assert sorted(k.data.tags["tactile_tune.trial_key"] for k in kids) == [
        "nshot/efficiency/split=0",
        "nshot/split=0",
        "nshot/split=1",
    ]
    for kid in kids:  # OL's default L2, searched on the split's knowledge classes, on every run
        assert kid.data.metrics["knowledge_l2"] in (1e-4, 1e-2)
        m = kid.data.metrics  # with the search's record, which the report judges the pick by
        assert {k for k in m if k.startswith("l2search_acc_")} == {"l2search_acc_0.0001", "l2search_acc_0.01"}
        assert m["knowledge_l2"] == max((1e-4, 1e-2), key=lambda v: (m[f"l2search_acc_{v:g}"], -v))
        # The material set as the run's datasets, and the trial process's own CPU and memory.
        inputs = {(d.dataset.name, d.tags[0].value) for d in kid.inputs.dataset_inputs}
        assert inputs == {("materials-synthetic", "training"), ("materials-synthetic-task", "test")}
        assert kid.data.metrics["system/rss_mb"] > 10 and "system/cpu_percent" in kid.data.metrics
    (eff,) = [k for k in kids if k.data.tags["tactile_tune.study"] == "efficiency"]
    assert eff.data.tags["tactile_tune.trial_key"] == "nshot/efficiency/split=0"
    path = client.download_artifacts(eff.info.run_id, "accuracies.csv", str(tmp_path / eff.info.run_id))
    eff_rows = list(csv.DictReader(open(path)))
    assert {(r["kind"], r["method"], r["shots"]) for r in eff_rows} == {
        ("method", m, n) for m in ("OL-mean", "NK") for n in ("1", "3")
    }
    assert len(eff_rows) == 2 * 2 * 2  # methods x shots x runs
    for m in ("OL-mean", "NK"):
        assert 0.0 <= eff.data.metrics[f"acc_{m}_3shot"] <= 1.0 and eff.data.metrics[f"sigmaR_{m}_3shot"] >= 0.0
    kids = [k for k in kids if k.data.tags["tactile_tune.study"] == "transfer"]

    from tactile_tune.runtime import native_bf16

    resolved = "bf16" if native_bf16(__import__("torch").device("cpu")) else "fp32"
    task_sets, all_accs, split_means = set(), {}, {}
    for kid in kids:
        # auto, the default, is recorded as asked and tagged as resolved on the trial's node
        assert kid.data.params["precision"] == "auto"
        assert kid.data.tags["tactile_tune.precision"] == resolved
        m = kid.data.metrics
        for name in method_names():
            for n in (1, 2):
                assert 0.0 <= m[f"acc_{name}_{n}shot"] <= 1.0
                assert m[f"sigmaR_{name}_{n}shot"] >= 0.0
        task = kid.data.tags["tactile_tune.task_classes"].split(",")
        assert len(task) == 6
        task_sets.add(tuple(task))
        path = client.download_artifacts(kid.info.run_id, "accuracies.csv", str(tmp_path / kid.info.run_id))
        rows = list(csv.DictReader(open(path)))
        method_rows = [r for r in rows if r["kind"] == "method"]
        assert len(method_rows) == len(method_names()) * 2 * 2  # methods x shots x runs
        # The per-split metric is the mean of the table's runs.
        accs = [float(r["accuracy"]) for r in method_rows if r["method"] == "OL-mean" and r["shots"] == "1"]
        for r in method_rows:
            all_accs.setdefault((r["method"], int(r["shots"])), []).append(float(r["accuracy"]))
        for key in {(r["method"], int(r["shots"])) for r in method_rows}:  # this split's mean over its runs
            split_means.setdefault(key, []).append(
                np.mean([float(r["accuracy"]) for r in method_rows if (r["method"], int(r["shots"])) == key])
            )
        assert abs(sum(accs) / len(accs) - m["acc_OL-mean_1shot"]) < 1e-9
        assert any(r["kind"] == "s_factor" for r in rows)
        marks = [r for r in rows if r["kind"] == "s_default"]  # Fig. 5's default strength, one a run
        assert [(r["method"], r["shots"], r["run"]) for r in marks] == [("OL-mean", "1", "0"), ("OL-mean", "1", "1")]
        models = client.search_logged_models([exp.experiment_id], filter_string=f"source_run_id = '{kid.info.run_id}'")
        assert [x.name for x in models] == [
            "tactnet2-knowledge-" + kid.data.tags["tactile_tune.trial_key"].replace("/", "-").replace("=", "-")
        ]
        shape = mlflow.models.get_model_info(models[0].model_uri).signature.inputs.inputs[0].shape
        assert shape[0] == -1  # exported with a dynamic batch
        net = mlflow.pytorch.load_model(models[0].model_uri)
        for b in (1, 7):
            assert net(torch.rand(b, *shape[1:])).shape[0] == b
    assert len(task_sets) == 2  # two different class splits

    tables = {a.path for a in client.list_artifacts(parent.info.run_id, "report/tables")}
    assert tables >= {"report/tables/table1.csv", "report/tables/table2.csv"}
    table1 = list(
        csv.DictReader(open(client.download_artifacts(parent.info.run_id, "report/tables/table1.csv", str(tmp_path))))
    )
    assert {(r["method"], int(r["shots"])) for r in table1} == set(all_accs)
    for r in table1:  # every cell recomputed from the per-split records: splits x runs tasks
        accs = np.asarray(all_accs[(r["method"], int(r["shots"]))])
        means = np.asarray(split_means[(r["method"], int(r["shots"]))])
        assert int(r["tasks"]) == len(accs) == 4 and int(r["splits"]) == len(means) == 2
        assert float(r["mean"]) == pytest.approx(means.mean())
        # over the split means (a split's runs share its knowledge network): Student t, 1 df
        assert float(r["ci95"]) == pytest.approx(stats.t.ppf(0.975, 1) * means.std(ddof=1) / np.sqrt(2))
    md = open(client.download_artifacts(parent.info.run_id, "report/report.md", str(tmp_path))).read()
    assert "Table I" in md and "Table II" in md and "| OL-mean |" in md
    judged = sum(l2_pick_resolved(k.data.metrics) for k in kids)  # the two transfer splits
    assert f"held-out accuracies on {judged} of 2 split(s)" in md
    plots = {a.path for a in client.list_artifacts(parent.info.run_id, "report/images")}
    assert plots >= {
        "report/images/accuracy_vs_n.png",
        "report/images/regularisation_strength.png",
        "report/images/tsne.png",
    }
    for p in plots:
        local = client.download_artifacts(parent.info.run_id, p, str(tmp_path))
        assert open(local, "rb").read(8) == b"\x89PNG\r\n\x1a\n"
