"""The typed trial configs: the wire round trip of every built-in plan, and the schema they declare."""

from __future__ import annotations

import json

import pytest

from tactile_tune.configs import GloveTrial, NShotTrial
from tactile_tune.search_spaces import glove_grid, nshot
from tactile_tune.search_spaces.registry import get_space

CONFIGS = {"glove_grid": GloveTrial, "nshot": NShotTrial}
MINIMAL = {"arch": "resnet10_v1", "lr": 1e-3, "epochs": 2, "batch_size": 8, "dropout": 0.1, "n_frames": 2}


@pytest.mark.parametrize("space", CONFIGS)
def test_every_built_in_trial_reads_and_writes_back_its_wire_dict_key_for_key(space):
    """The plans write their trials through the typed config, and the trainables read them back:
    the wire dict (keys, values and their order) and the plan's digest come out as they went in."""
    sp, config = get_space(space), CONFIGS[space]
    for profile in sp.profiles():
        plan = sp.plan(study="all", profile=profile, sets={}, threads=2)
        for t in plan.trials:
            wire = t.wire()
            assert list(config.from_wire(wire).to_wire().items()) == list(wire.items())


def test_a_default_is_what_an_absent_key_means_and_is_not_written():
    """An older record without ``fusion`` trains STAG's head, and writing it back adds no key."""
    trial = GloveTrial.from_wire({**MINIMAL, "lr_period": 1e3, "seed": 0})
    assert (trial.fusion, trial.batchnorm, trial.read_at, trial.requested_precision()) == (
        "conv",
        "autocast",
        [],
        "fp32",
    )
    assert "fusion" not in trial.to_wire()
    changed = trial.but(fusion="mean")
    assert changed.to_wire()["fusion"] == "mean" and "fusion" not in trial.to_wire()


def test_a_required_key_missing_is_refused_by_name():
    with pytest.raises(KeyError, match="lr_period"):
        GloveTrial.from_wire({**MINIMAL, "seed": 0})


def test_a_key_no_field_names_travels_as_extra():
    """An nshot search trial's knobs are keys of its method, not of the space: kept, in place."""
    plan = get_space("nshot").search_plan(
        profile="smoke", sets={"method": "OL-FCL"}, threads=1, trials=2, sampler="tpe", scheduler="fifo"
    )
    wire = {**plan.search.base, "steps": 40, "lr": 0.01, "seed": 0, "key": "k", "run_name": "r"}
    trial = NShotTrial.from_wire(wire)
    assert trial.knob_values() == {k: wire[k] for k in wire["knobs"]}
    assert json.dumps(trial.to_wire(), sort_keys=True) == json.dumps(wire, sort_keys=True)


def test_settable_and_required_come_from_the_fields():
    """``--set``'s rules and rerun's required keys are the configs' own: one place per schema."""
    assert glove_grid.SETTABLE.items() >= GloveTrial.settable().items()
    assert set(glove_grid.SETTABLE) - set(GloveTrial.settable()) == {"repeats", "split"}  # the plan's
    assert nshot.SETTABLE == NShotTrial.settable()
    assert get_space("glove_grid").required == GloveTrial.required()
    assert get_space("nshot").required == NShotTrial.required()
    assert set(GloveTrial.required()) == {*MINIMAL, "lr_period", "seed"}
