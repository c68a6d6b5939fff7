"""The nshot search's plan, its knobs over the method registry, and its confirmation trials."""

import hashlib
import json

import pytest

from tactile_tune.errors import InputError
from tactile_tune.methods.registry import method_class, method_names
from tactile_tune.search_spaces.nshot import PROFILES
from tactile_tune.search_spaces.nshot_search import KNOBS, best_trials, knobs_of, search_plan, searchable_methods
from tactile_tune.trials import complete_spec


def _plan(sets, **kw):
    args = {"profile": "smoke", "threads": 1, "trials": 3, "sampler": "tpe", "scheduler": "fifo", **kw}
    return search_plan(sets=sets, **args)


def test_knobs_come_from_each_methods_hparam_names():
    assert knobs_of("OL-mean") == ["steps", "s"]
    assert knobs_of("OL-FCL") == ["lr"]  # its steps cap a fit that stops at its loss plateau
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


@pytest.mark.parametrize(
    "sets, kw, message",
    [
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
    ],
)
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


def test_the_search_and_its_confirmation_are_the_recorded_ones():
    # Re-pinned 2026-12-17: the search's base carries the real protocol's NK step floor and OL's
    # L2 grid, so that the confirmation trials run the protocol a grid sweep runs (no fixed l2).
    s = _plan({"method": "OL-mean"}).search
    assert hashlib.sha1(json.dumps(s.base, default=str).encode()).hexdigest()[:16] == "e2899443bf8b2e79"
    best = json.loads(json.dumps(complete_spec({**s.base, "steps": 12, "s": 2.5}, "f00d_1")))  # as a record holds it
    trials = best_trials(best, 2)
    rows = [[t.key, t.study, t.repeat, t.run_name, t.config, list(t.read_at)] for t in trials]
    assert hashlib.sha1(json.dumps(rows, default=str).encode()).hexdigest()[:16] == "2e7cc20f6b9ee7de"
    assert "l2" not in trials[0].config and trials[0].config["l2_grid"] == list(PROFILES["smoke"].l2_grid)
    assert trials[0].config["nk_steps"] == PROFILES["smoke"].nk_steps
    assert "l2" in s.base  # the search's own inner knowledge net keeps a fixed L2
