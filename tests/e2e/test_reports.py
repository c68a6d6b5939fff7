"""Reports, compare and the UI, from the record of real smoke sweeps (sqlite store, local Ray): the
session's shared glove record."""

import csv
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest
from click.testing import CliRunner
from mlflow.tracking import MlflowClient
from scipy import stats

from tactile_tune.cli import main
from tactile_tune.reports.stats import summarize

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def store(glove_record):
    """The session's glove record (tests/e2e/conftest.py): two finished glove sweeps,
    ``nframes`` and ``optimized``, of two repeats each. A test that edits its runs works on
    :func:`_copy`. Logging a report adds to the parent run's ``report/`` only (a copy's runs
    still point at this store's artifacts, so logging from a copy would write here anyway)."""
    return glove_record.path


def _cli(*args):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


def _in(d, *args):
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(d)
        return _cli(*args)


def _parent(client, sweep):
    """The glove experiment and the parent run of ``sweep`` in a store."""
    exp = client.get_experiment_by_name("glove_grid")
    return exp, client.search_runs(
        [exp.experiment_id], f"tags.`tactile_tune.sweep` = '{sweep}' and tags.`tactile_tune.role` = 'sweep'"
    )[0]


def _copy(store, tmp_path, sweep):
    """A copy of the store to edit: (folder, client, experiment, the sweep's parent run)."""
    work = tmp_path / "copy"
    shutil.copytree(store, work, symlinks=True)
    client = MlflowClient(f"sqlite:///{work / 'mlflow.db'}")
    return (work, client, *_parent(client, sweep))


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def _final_metrics(store, sweep):
    """study value -> metric -> values over repeats, straight from the child runs."""
    client = MlflowClient(f"sqlite:///{store / 'mlflow.db'}")
    exp, parent = _parent(client, sweep)
    kids = client.search_runs([exp.experiment_id], f"tags.`mlflow.parentRunId` = '{parent.info.run_id}'")
    out = {}
    for k in kids:
        for m, v in k.data.metrics.items():
            out.setdefault(k.data.params["value"], {}).setdefault(m, []).append(v)
        out[k.data.params["value"]].setdefault("seed", []).append(k.data.params["seed"])  # the pairs
    return out


def test_glove_report_tables_equal_a_recomputation_from_mlflow(store, tmp_path):
    r = _in(store, "report", "glove_grid", "--sweep", "nframes", "--format", "csv", "--out", str(tmp_path / "csv"))
    assert r.exit_code == 0, r.output
    assert "logged on parent run" in r.output
    tables = {p.stem for p in (tmp_path / "csv" / "tables").glob("*.csv")}
    assert tables == {"findings", "study_nframes", "random_vs_cluster", "best_per_class", "inference", "glove_grid"}

    truth = _final_metrics(store, "nframes")
    rows = _rows(tmp_path / "csv" / "tables" / "study_nframes.csv")
    assert [(x["value"], x["epoch"], x["n"]) for x in rows] == [("1", "1", "2"), ("2", "1", "2")]
    for row in rows:
        for m in ("test_top1", "test_cluster_top3", "val_top1"):
            s = summarize(truth[row["value"]][m])
            assert float(row[f"{m}_mean"]) == pytest.approx(s["mean"])
            assert float(row[f"{m}_std"]) == pytest.approx(s["std"])
            assert float(row[f"{m}_ci95"]) == pytest.approx(s["ci95"])  # t(0.975, 1) * std / sqrt(2)
            assert s["ci95"] == pytest.approx(12.7062 * s["std"] / np.sqrt(2), rel=1e-4)

    pairs = _rows(tmp_path / "csv" / "tables" / "random_vs_cluster.csv")
    for row in pairs:  # paired per repeat: the mean difference is the difference of the means
        t = truth[str(row["n_frames"])]
        assert float(row["diff_mean"]) == pytest.approx(np.mean(t["test_cluster_top1"]) - np.mean(t["test_top1"]))
    found = {x["comparison"]: x for x in _rows(tmp_path / "csv" / "tables" / "findings.csv")}
    t1, t2 = truth["1"]["test_top1"], truth["2"]["test_top1"]
    n2 = found["N=2 vs N=1"]
    assert float(n2["difference"]) == pytest.approx(np.mean(t2) - np.mean(t1))
    # paired by seed (every configuration of a study trains repeat r with one seed); the smoke
    # nframes family is this one comparison, so Holm's p is the test's own
    by_seed = {v: dict(zip(truth[v]["seed"], truth[v]["test_top1"])) for v in ("1", "2")}
    seeds = sorted(by_seed["1"])
    p = stats.ttest_rel([by_seed["2"][s] for s in seeds], [by_seed["1"][s] for s in seeds]).pvalue
    assert n2["paired"] == "True" and float(n2["p"]) == pytest.approx(p) and float(n2["p_holm"]) == pytest.approx(p)
    assert n2["resolved"] == str(bool(p <= 0.05))
    paired = found["N=2: cluster − random, paired"]
    assert float(paired["difference"]) == pytest.approx(np.mean(truth["2"]["test_cluster_top1"]) - np.mean(t2))
    per_class = _rows(tmp_path / "csv" / "tables" / "best_per_class.csv")
    assert len(per_class) == 27 and all(x["n"] == "2" for x in per_class)
    timing = _rows(tmp_path / "csv" / "tables" / "inference.csv")
    assert {(x["arch"], x["n_frames"]) for x in timing} == {("resnet10_v1", "1"), ("resnet10_v1", "2")}
    assert all(float(x["s_per_sample_batch1"]) > 0 for x in timing)
    # the times the sweep recorded at its end: a rebuilt report reads them, to the digit
    r = _in(store, "report", "glove_grid", "--sweep", "nframes", "--format", "csv", "--out", str(tmp_path / "again"))
    assert r.exit_code == 0, r.output
    assert _rows(tmp_path / "again" / "tables" / "inference.csv") == timing


def test_glove_report_markdown_and_html_with_images(store, tmp_path):
    for fmt in ("md", "html"):
        r = _in(
            store,
            "report",
            "glove_grid",
            "--sweep",
            "optimized",
            "--format",
            fmt,
            "--out",
            str(tmp_path / "out"),
            "--no-log",
        )
        assert r.exit_code == 0, r.output
    md = (tmp_path / "out" / "report.md").read_text()
    assert md.startswith("# Glove grid: sweep optimized (smoke profile)")
    assert "Data: SYNTHETIC" in md and "not the paper's results" in md
    assert "INCOMPLETE" not in md
    assert "## Table 1: before vs after optimisation" in md
    table1 = [ln for ln in md.splitlines() if ln.startswith(("| before", "| after"))]
    assert len(table1) == 2 and "/ 76.0" in table1[0] and "/ 80.1" in table1[1]  # the paper beside
    assert "Split: by recording" in md and "random 7:1:2" in md  # named beside the paper's numbers
    assert "## Findings: what this sweep resolves" in md
    html = (tmp_path / "out" / "report.html").read_text()
    images = sorted((tmp_path / "out" / "images").iterdir())
    assert images and all(p.read_bytes()[:8] == PNG for p in images)
    for p in images:
        assert f"images/{p.name}" in html and f"images/{p.name}" in md


def test_a_partial_sweep_says_so(store, tmp_path):
    work, client, exp, parent = _copy(store, tmp_path, "nframes")
    kid = client.search_runs([exp.experiment_id], f"tags.`mlflow.parentRunId` = '{parent.info.run_id}'")[0]
    client.update_run(kid.info.run_id, "RUNNING")  # as an interrupted sweep leaves it
    client.set_tag(parent.info.run_id, "tactile_tune.state", "interrupted")
    r = _in(
        work,
        "report",
        "glove_grid",
        "--sweep",
        "nframes",
        "--format",
        "csv",
        "--no-log",
        "--tracking-uri",
        f"sqlite:///{work / 'mlflow.db'}",
    )
    assert r.exit_code == 0, r.output
    assert "INCOMPLETE: sweep nframes was interrupted; 1 of 4 trials are missing" in r.output
    rows = _rows(work / "reports" / "nframes" / "tables" / "study_nframes.csv")
    assert sorted(x["n"] for x in rows) == ["1", "2"]  # the unfinished repeat is left out


def test_a_copied_store_reports_without_anything_else(store, tmp_path):
    """Only mlflow.db and mlruns/ travel; the original folder is gone."""
    moved = tmp_path / "elsewhere"
    moved.mkdir()
    original = store.parent / (store.name + "-away")
    shutil.copy(store / "mlflow.db", moved)
    shutil.copytree(store / "mlruns", moved / "mlruns")
    store.rename(original)
    try:
        r = _in(
            moved, "report", "glove_grid", "--sweep", "nframes", "--tracking-uri", f"sqlite:///{moved / 'mlflow.db'}"
        )
    finally:
        original.rename(store)
    assert r.exit_code == 0, r.output
    assert "not logged on the parent run: the store was copied" in r.output
    md = (moved / "reports" / "nframes" / "report.md").read_text()
    assert "## Best configuration" in md  # read from the children's per-class artifacts


def test_compare_lines_up_two_sweeps(store):
    r = _in(store, "compare", "nframes", "optimized")
    assert r.exit_code == 2  # no configuration in common
    assert "share no finished configuration" in r.output
    assert "only in A: nframes 1 @1; nframes 2 @1" in r.output
    r = _in(store, "compare", "nframes", "nframes")
    assert r.exit_code == 0, r.output
    body = [ln for ln in r.output.splitlines() if "nframes 1" in ln or "nframes 2" in ln]
    assert len(body) == 2 * 4  # two configurations x four test metrics
    assert all("+0.0" in ln and ln.rstrip(" │").endswith(" no") for ln in body), r.output  # against itself


def test_report_errors_are_one_line(store, tmp_path):
    cases = [
        (("report", "glove_grid", "--tracking-uri", f"sqlite:///{tmp_path / 'none.db'}"), "no MLflow store at"),
        (("report", "nshot", "--tracking-uri", f"sqlite:///{store / 'mlflow.db'}"), "no sweep of nshot in"),
        (
            ("report", "glove_grid", "--sweep", "nope", "--tracking-uri", f"sqlite:///{store / 'mlflow.db'}"),
            "no sweep named 'nope' of glove_grid",
        ),
        (("report", "bogus"), "unknown search space 'bogus'"),
        (("compare", "nframes", "nope", "--tracking-uri", f"sqlite:///{store / 'mlflow.db'}"), "no sweep named 'nope'"),
    ]
    MlflowClient(f"sqlite:///{tmp_path / 'empty.db'}").search_experiments()  # an empty store
    cases.append(
        (("report", "glove_grid", "--tracking-uri", f"sqlite:///{tmp_path / 'empty.db'}"), "no sweep of glove_grid")
    )
    for args, message in cases:
        r = _in(tmp_path, *args)
        assert r.exit_code == 2, (args, r.output)
        lines = r.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], r.output
    assert not (tmp_path / "reports").exists()


def test_ui_serves_the_store_on_loopback_and_stops_on_sigint(store):
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    taken = busy.getsockname()[1]
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "tactile_tune.cli", "ui", "--port", str(taken)],
        cwd=store,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        lines = []
        while not any(ln.startswith("Ctrl-C") for ln in lines):
            line = proc.stdout.readline()
            assert line, "".join(lines)
            lines.append(line)
        assert f"port {taken} is taken" in lines[0]
        url = next(ln.split()[0] for ln in lines if ln.strip().startswith("http://127.0.0.1:"))
        assert not url.endswith(f":{taken}/")
        with urllib.request.urlopen(url + "health", timeout=10) as resp:
            assert resp.status == 200
        client = MlflowClient(f"sqlite:///{store / 'mlflow.db'}")
        exp = client.get_experiment_by_name("glove_grid").experiment_id
        req = urllib.request.Request(
            url + "api/2.0/mlflow/runs/search",
            method="POST",
            data=json.dumps({"experiment_ids": [exp], "max_results": 100}).encode(),
            headers={"Content-Type": "application/json"},
        )
        with urllib.request.urlopen(req, timeout=10) as resp:
            runs = json.loads(resp.read())["runs"]
        assert len(runs) == len(client.search_runs([exp])) == 2 + 8  # two sweeps, 4 trials each
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
        time.sleep(0.5)
        with pytest.raises(OSError):
            urllib.request.urlopen(url + "health", timeout=2)
    finally:
        busy.close()
        if proc.poll() is None:
            proc.kill()


def test_report_out_touches_and_uploads_only_its_own_files(store, tmp_path):
    # A folder that is not empty and holds no report of ours is refused, untouched.
    mine = tmp_path / "mine"
    (mine / "images").mkdir(parents=True)
    (mine / "images" / "photo.jpg").write_bytes(b"not ours")
    r = _in(store, "report", "glove_grid", "--sweep", "optimized", "--out", str(mine))
    assert r.exit_code == 2 and "holds no report of tactile-tune's" in r.stderr
    assert sorted(p.name for p in mine.rglob("*")) == ["images", "photo.jpg"]
    # So is the store's own folder (the audit's `--out .`).
    r = _in(store, "report", "glove_grid", "--sweep", "optimized", "--out", ".")
    assert r.exit_code == 2 and "holds no report of tactile-tune's" in r.stderr

    # Our own folder is reused: a file put beside the report, or in its images/, survives a
    # rewrite and is never uploaded.
    out = tmp_path / "out"
    assert _in(store, "report", "glove_grid", "--sweep", "optimized", "--out", str(out), "--no-log").exit_code == 0
    (out / "notes.txt").write_text("mine")
    (out / "images" / "sketch.png").write_bytes(PNG)
    r = _in(store, "report", "glove_grid", "--sweep", "optimized", "--out", str(out))
    assert r.exit_code == 0 and "logged on parent run" in r.output, r.output
    assert (out / "notes.txt").read_text() == "mine" and (out / "images" / "sketch.png").exists()
    client = MlflowClient(f"sqlite:///{store / 'mlflow.db'}")
    _, parent = _parent(client, "optimized")
    logged = {a.path for a in client.list_artifacts(parent.info.run_id, "report")}
    images = {a.path for a in client.list_artifacts(parent.info.run_id, "report/images")}
    assert "report/report.html" in logged and "report/notes.txt" not in logged
    assert images and "report/images/sketch.png" not in images
    assert not any(".tactile-tune-report" in p for p in logged)


def test_a_sweep_name_from_the_store_is_made_safe_before_it_names_a_folder(store, tmp_path):
    work, client, exp, parent = _copy(store, tmp_path, "nframes")
    client.set_tag(parent.info.run_id, "tactile_tune.sweep", "../../escaped")  # an edited store
    r = _in(
        work,
        "report",
        "glove_grid",
        "--sweep",
        "../../escaped",
        "--no-log",
        "--tracking-uri",
        f"sqlite:///{work / 'mlflow.db'}",
    )
    assert r.exit_code == 0, r.output
    assert (work / "reports" / "_.._escaped" / "report.md").is_file()
    assert not (tmp_path / "escaped").exists() and not (work.parent.parent / "escaped").exists()
