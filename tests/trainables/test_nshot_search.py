"""An nshot search trial: no task class is ever read, and the inner network is trained once per setting."""

import dataclasses

import numpy as np
import pytest
import torch

from tactile_tune.configs import NShotTrial
from tactile_tune.data.materials_synth import generate_materials
from tactile_tune.search_spaces.nshot_search import search_plan
from tactile_tune.trainables.nshot_search import inner_knowledge, score_knobs
from tactile_tune.trials import draw_split, inner_split


def _plan(sets, **kw):
    args = {"profile": "smoke", "threads": 1, "trials": 3, "sampler": "tpe", "scheduler": "fifo", **kw}
    return search_plan(sets=sets, **args)


@pytest.fixture(scope="module")
def materials():
    return generate_materials(seed=3, samples_per_class=8, length=64)


def _poisoned(ds, classes):
    X = ds.X.copy()
    X[np.isin(ds.y, classes)] = np.nan
    return dataclasses.replace(ds, X=X, fingerprint=ds.fingerprint + "-poisoned-" + "-".join(map(str, classes)))


def test_a_trial_never_reads_a_task_class(materials, tmp_path):
    """Task classes of split 0 set to NaN change nothing; inner-validation classes set to NaN do."""
    torch.set_num_threads(1)
    cfg = {**_plan({"method": "OL-mean"}).search.base, "knowledge_epochs": 1, "steps": 10, "s": 1.0}
    task, _ = draw_split(0, 36)
    trial = NShotTrial.from_wire({**cfg, "seed": 0})  # a searched trial's seed is its own
    clean = score_knobs(trial, materials, inner_knowledge(materials, cfg, tmp_path))
    assert 0.0 <= clean["val_acc"] <= 1.0
    assert clean["val_acc"] == pytest.approx(np.mean([clean["val_acc_1shot"], clean["val_acc_2shot"]]))

    hidden = _poisoned(materials, task)
    inner = inner_knowledge(hidden, cfg, tmp_path)
    assert all(torch.isfinite(v).all() for v in inner.values() if v.is_floating_point())
    assert score_knobs(trial, hidden, inner) == clean

    seen = _poisoned(materials, inner_split(36)[1])  # the control: a class a trial does read
    assert score_knobs(trial, seen, inner_knowledge(seen, cfg, tmp_path)) != clean


def test_the_inner_network_is_trained_once_and_read_back(materials, tmp_path):
    cfg = {**_plan({"method": "OL-mean"}).search.base, "knowledge_epochs": 1}
    first = inner_knowledge(materials, cfg, tmp_path)
    files = list((tmp_path / "nshot_inner").glob("*.pt"))
    assert len(files) == 1
    marked = {**first, "ol.bias": first["ol.bias"] + 1.0}
    torch.save(marked, files[0])
    assert torch.equal(inner_knowledge(materials, cfg, tmp_path)["ol.bias"], marked["ol.bias"])  # read, not retrained
    files[0].write_bytes(b"not a checkpoint")
    again = inner_knowledge(materials, cfg, tmp_path)  # a damaged cache: trained again, the same
    assert all(torch.equal(first[k], again[k]) for k in first)
    inner_knowledge(materials, {**cfg, "l2": 1e-3}, tmp_path)  # another setting: another file
    assert len(list((tmp_path / "nshot_inner").glob("*.pt"))) == 2
