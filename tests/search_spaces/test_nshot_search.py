"""The nshot search's plan, its knobs over the method registry, and no task class in a trial."""

import dataclasses
import hashlib
import json

import numpy as np
import pytest
import torch

from tactile_tune.data.materials import generate_materials
from tactile_tune.errors import InputError
from tactile_tune.methods.registry import method_class, method_names
from tactile_tune.search_spaces.nshot import PROFILES
from tactile_tune.search_spaces.nshot_search import KNOBS, best_trials, knobs_of, search_plan, searchable_methods
from tactile_tune.trainables.nshot_search import inner_knowledge, score_knobs
from tactile_tune.trials import complete_spec, draw_split, inner_split


def _plan(sets, **kw):
    args = {"profile": "smoke", "threads": 1, "trials": 3, "sampler": "tpe", "scheduler": "fifo", **kw}
    return search_plan(sets=sets, **args)


def test_the_inner_classes_split_split_0s_knowledge_classes_and_avoid_its_task_classes():
    task, know = draw_split(0, 36)
    inner_know, inner_val = inner_split(36)
    assert inner_split(36) == (inner_know, inner_val)  # a fixed draw
    assert len(inner_val) == 6 and len(inner_know) == 24
    assert sorted(inner_know + inner_val) == know
    assert not set(task) & set(inner_know + inner_val)


def test_knobs_come_from_each_methods_hparam_names():
    assert knobs_of("OL-mean") == ["steps", "s"]
    assert knobs_of("OL-FCL") == ["steps", "lr"]
    assert knobs_of("NK") == ["lr", "epochs", "batch_size"]  # search_episodes: moot with lr and epochs given
    assert knobs_of("NN") == [] and knobs_of("Siamese") == []


@pytest.mark.parametrize("method", method_names())
@pytest.mark.parametrize("profile", list(PROFILES))
def test_every_method_is_searchable_or_refused(method, profile):
    """Registering a method with knobs is what makes it searchable; every default distribution
    lies inside its knob's range."""
    if not knobs_of(method):
        assert method not in searchable_methods()
        with pytest.raises(InputError, match=f"method {method} has no knobs to search"):
            _plan({"method": method}, profile=profile)
        return
    assert not method_class(method).needs_siamese  # the confirmation trials carry no Siamese settings
    p = _plan({"method": method}, profile=profile)
    assert set(p.search.params) == set(knobs_of(method)) <= set(method_class(method).hparam_names)
    for name, d in p.search.params.items():
        k = KNOBS[name]
        for bound in d.args:
            assert isinstance(bound, k.kind)
            assert bound > k.low if k.low_open else bound >= k.low
            assert k.high is None or bound <= k.high


def test_a_knob_given_with_set_is_fixed_and_not_searched():
    p = _plan({"method": "ol-MEAN", "s": "0.5", "knowledge_epochs": "3"}, shots="1,2", splits=3, runs=4)
    s = p.search
    assert list(s.params) == ["steps"] and s.metric == "val_acc" and s.repeats == 3
    assert s.base["method"] == "OL-mean" and s.base["s"] == 0.5 and s.base["knobs"] == ["steps", "s"]
    assert s.base["knowledge_epochs"] == 3 and s.base["shots"] == [1, 2] and s.base["runs"] == 4
    assert p.total == 3 + 3 and p.study == "search-OL-mean"
    spec = complete_spec({**s.base, "steps": 12}, "abc123")
    assert spec["key"] == "nshot/search/abc123" and spec["run_name"] == "OL-mean steps=12"


@pytest.mark.parametrize("sets, kw, message", [
    ({}, {}, "nshot --search optuna needs --set method=NAME, one of the methods with knobs: NK, OL-FCL"),
    ({"method": "OL-max"}, {}, "unknown method 'OL-max'; methods with knobs to search: NK"),
    ({"method": "NN"}, {}, "method NN has no knobs to search"),
    ({"method": "OL-mean"}, {"scheduler": "asha"}, "--scheduler asha does not apply to nshot"),
    ({"method": "OL-mean"}, {"trials": 0}, "--trials=0 is out of range"),
    ({"method": "OL-mean", "lr": "0.1"}, {}, "unknown --set key 'lr' for nshot --search optuna"),
    ({"method": "OL-mean", "steps": "0"}, {}, "steps=0 is out of range"),
    ({"method": "OL-mean", "s": "-1"}, {}, "s=-1 is out of range"),
    ({"method": "OL-mean", "steps": "5", "s": "1"}, {}, "nothing to search: every parameter is fixed"),
    ({"method": "OL-mean"}, {"runs": 0}, "--runs=0 is out of range"),
])
def test_bad_searches(sets, kw, message):
    with pytest.raises(InputError, match=message.replace("(", r"\(")):
        _plan(sets, **kw)


def test_the_confirmation_runs_the_protocol_with_the_defaults_and_the_best_knobs():
    base = _plan({"method": "OL-mean"}).search.base
    best = complete_spec({**base, "steps": 33, "s": 2.5}, "t1")
    trials = best_trials(best, 2)
    assert [t.key for t in trials] == ["nshot/best/split=0", "nshot/best/split=1"]
    for i, t in enumerate(trials):
        c = t.config
        assert (c["split"], c["seed"], c["study"]) == (i, i, "best")
        assert c["methods"] == ["OL-mean"] and c["tuned"] == {"OL-mean": {"steps": 33, "s": 2.5}}
        assert "searched" not in c and c["s_factors"] == []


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
    clean = score_knobs(cfg, materials, inner_knowledge(materials, cfg, tmp_path))
    assert 0.0 <= clean["val_acc"] <= 1.0
    assert clean["val_acc"] == pytest.approx(np.mean([clean["val_acc_1shot"], clean["val_acc_2shot"]]))

    hidden = _poisoned(materials, task)
    inner = inner_knowledge(hidden, cfg, tmp_path)
    assert all(torch.isfinite(v).all() for v in inner.values() if v.is_floating_point())
    assert score_knobs(cfg, hidden, inner) == clean

    seen = _poisoned(materials, inner_split(36)[1])  # the control: a class a trial does read
    assert score_knobs(cfg, seen, inner_knowledge(seen, cfg, tmp_path)) != clean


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


def test_the_search_and_its_confirmation_are_the_recorded_ones():
    # Digests from the code before search_plan was split and best_trials read TrialConfig.
    s = _plan({"method": "OL-mean"}).search
    assert hashlib.sha1(json.dumps(s.base, default=str).encode()).hexdigest()[:16] == "b6daacabc8efc1b3"
    best = json.loads(json.dumps(complete_spec({**s.base, "steps": 12, "s": 2.5}, "f00d_1")))  # as a record holds it
    trials = best_trials(best, 2)
    rows = [[t.key, t.study, t.repeat, t.run_name, t.config, list(t.read_at)] for t in trials]
    assert hashlib.sha1(json.dumps(rows, default=str).encode()).hexdigest()[:16] == "505ec63c4ca8fff2"
    assert list(trials[0].config)[:10] == ["knowledge_lr", "l2", "feature_dim", "precision", "knowledge_epochs",
                                           "finetune_steps", "nk_epochs", "shots", "runs", "threads"]
