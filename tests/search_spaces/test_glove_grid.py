import hashlib
import json

import pytest

from tactile_tune.errors import InputError
from tactile_tune.search_spaces.glove_grid import STUDIES, best_trials, plan, search_plan
from tactile_tune.search_spaces.glove_profiles import PROFILES
from tactile_tune.trials import BEST_SEED_BASE, complete_spec


@pytest.mark.parametrize("profile", list(PROFILES))
def test_every_study_plans_with_unique_stable_keys(profile):
    a = plan("all", profile, {})
    keys = [t.key for t in a.trials]
    assert len(keys) == len(set(keys))
    assert keys == [t.key for t in plan("all", profile, {}).trials]
    assert {t.study for t in a.trials} == set(STUDIES)


def test_paper_profile_is_the_protocol():
    p = plan("lr", "paper", {})
    assert len(p.trials) == 6 * 10
    assert p.trials[0].key == "glove_grid/lr/lr=0.1/repeat=0"
    assert {t.config["epochs"] for t in p.trials} == {1}
    assert {t.config["n_frames"] for t in p.trials} == {3}
    assert sorted({t.config["seed"] for t in p.trials}) == list(range(10))


def test_learning_curve_studies_run_once_per_repeat():
    ep = plan("epochs", "paper", {})
    assert len(ep.trials) == 10  # not 4 x 10: read off one curve per repeat
    assert ep.trials[0].config["epochs"] == 100
    assert ep.trials[0].read_at == (1, 30, 50, 100)
    arch = plan("arch", "paper", {})
    assert len(arch.trials) == 4 * 10  # ResNet50, both readings of ResNet18, ResNet10-v1
    assert arch.trials[0].read_at == (1, 30, 50, 100, 200)


def test_quick_profile_scales_down():
    q = plan("nframes", "quick", {})
    assert sorted({t.config["n_frames"] for t in q.trials}) == [1, 2, 3]
    assert {t.config["n_frames"] for t in plan("arch", "quick", {}).trials} == {1}
    assert {t.config["epochs"] for t in q.trials} == {PROFILES["quick"].epochs(30)}


def test_set_overrides_fixed_values():
    p = plan("nframes", "smoke", {"epochs": "5", "arch": "resnet18"})
    assert {t.config["epochs"] for t in p.trials} == {5}
    assert {t.config["arch"] for t in p.trials} == {"resnet18"}


@pytest.mark.parametrize(
    "sets, message",
    [
        ({"colour": "red"}, "unknown --set key 'colour'"),
        ({"lr": "-1"}, "lr=-1 is out of range"),
        ({"lr": "fast"}, "bad value for lr"),
        ({"epochs": "0"}, "epochs=0 is out of range"),
        ({"dropout": "1.5"}, "dropout=1.5 is out of range"),
        ({"arch": "vgg"}, "unknown model 'vgg'"),
        ({"n_frames": "9"}, "n_frames=9 is out of range"),
    ],
)
def test_bad_sets(sets, message):
    with pytest.raises(InputError, match=message):
        plan("batch_size", "smoke", sets)


def test_setting_the_varied_value_is_refused():
    with pytest.raises(InputError, match="conflicts with study 'lr'"):
        plan("lr", "smoke", {"lr": "0.1"})


@pytest.mark.parametrize(
    "study, profile, message",
    [
        ("colour", "smoke", "unknown study 'colour'"),
        ("lr", "huge", "unknown profile 'huge'"),
    ],
)
def test_unknown_names(study, profile, message):
    with pytest.raises(InputError, match=message):
        plan(study, profile, {})


def _rows_digest(trials) -> str:
    """Every field of every trial, in the order built (json without sort_keys keeps dict order)."""
    rows = [[t.key, t.study, t.repeat, t.run_name, t.config, list(t.read_at)] for t in trials]
    return hashlib.sha1(json.dumps(rows, default=str).encode()).hexdigest()[:16]


def test_plans_are_the_ones_recorded_sweeps_were_built_from():
    # Digests of the plans the code built before the shared-trial signature and the best repeats
    # read the config through TrialConfig: the same trials, configs and key order.
    # Re-pinned on 2026-12-25: quick's and paper's architecture study gained resnet18_3x3 (the
    # second reading of the paper's ResNet18); smoke's first two architectures are unchanged.
    assert _rows_digest(plan("all", "quick", {}, threads=1).trials) == "32100831f57df99e"
    assert _rows_digest(plan("all", "smoke", {}, threads=2).trials) == "2a530861e20a753a"
    assert _rows_digest(plan("all", "paper", {}, threads=1).trials) == "f5537ebcf1657383"
    sets = {"repeats": "2", "normalization": "paper", "fail_at_epoch": "2"}
    assert _rows_digest(plan("lr", "smoke", sets, threads=1).trials) == "3b458b12c302ec8d"


def test_a_fusion_is_set_on_every_trial_only_when_asked_for():
    # unset, no trial carries the key (the digests above hold), and the model is STAG's head
    assert not any("fusion" in t.config for t in plan("all", "smoke", {}).trials)
    mean = plan("nframes", "smoke", {"fusion": "mean"}).trials
    assert mean and all(t.config["fusion"] == "mean" for t in mean)
    assert search_plan("smoke", {"fusion": "mean"}, 1, 4, "tpe", "fifo").search.base["fusion"] == "mean"
    with pytest.raises(InputError, match="unknown fusion 'max'; known: conv, mean"):
        plan("nframes", "smoke", {"fusion": "max"})


def test_batchnorm_in_fp32_is_set_on_every_trial_only_when_asked_for():
    assert not any("batchnorm" in t.config for t in plan("all", "smoke", {}).trials)
    fp32 = plan("nframes", "smoke", {"batchnorm": "fp32"}).trials
    assert fp32 and all(t.config["batchnorm"] == "fp32" for t in fp32)
    with pytest.raises(InputError, match="unknown batchnorm 'fp16'; known: autocast, fp32"):
        plan("nframes", "smoke", {"batchnorm": "fp16"})


def test_the_best_configuration_repeats_with_fresh_seeds_as_recorded():
    base = search_plan("smoke", {}, 1, 4, "tpe", "fifo").search.base
    best = complete_spec({**base, "lr": 0.00123456, "batch_size": 64, "dropout": 0.25, "n_frames": 2}, "abc123")
    trials = best_trials(best, 3)
    assert _rows_digest(trials) == "eaf6a5f6f391d8f6"
    assert [t.config["seed"] for t in trials] == [BEST_SEED_BASE, BEST_SEED_BASE + 1, BEST_SEED_BASE + 2]
    assert list(trials[0].config)[-2:] == ["repeat", "seed"] and "key" not in trials[0].config


def test_a_seed_base_replicates_the_grid_with_other_seeds():
    base, other = plan("all", "smoke", {}), plan("all", "smoke", {"seed": "100"})
    assert [t.key for t in other.trials] == [t.key for t in base.trials]
    assert [t.config["seed"] for t in other.trials] == [t.config["seed"] + 100 for t in base.trials]
    assert "seeds 100 to" in other.description and "seeds" not in base.description
    with pytest.raises(InputError, match="seed=-1 is out of range"):
        plan("all", "smoke", {"seed": "-1"})
    with pytest.raises(InputError, match="a search draws each trial's seed"):
        search_plan("smoke", {"seed": "5"}, 1, 4, "tpe", "fifo")
