"""--budget and --repeats auto: the options, the cost model, and what the run says up front."""

import pytest

from tactile_tune.cli import _race, parse_duration
from tactile_tune.errors import InputError
from tactile_tune.orchestrator.budget import CostModel, first_pass_line, per_epoch_units
from tactile_tune.orchestrator.progress import ProgressLine
from tactile_tune.search_spaces.glove_grid import relative_cost


@pytest.mark.parametrize("text, seconds", [("90s", 90), ("15m", 900), ("2h", 7200), ("1h30m", 5400), (" 2m 5s", 125)])
def test_durations(text, seconds):
    assert parse_duration(text) == seconds


@pytest.mark.parametrize("text", ["", "15", "15x", "m", "-5m", "0s", "31000h", "1.5h"])
def test_a_bad_duration_is_one_line(text):
    with pytest.raises(InputError, match="--budget"):
        parse_duration(text)


def test_the_quick_glove_grid_races_in_15_minutes_by_default():
    race = _race("glove_grid", "quick", "grid", {}, None, None, None)
    assert (race.n_min, race.n_max, race.budget_s) == (3, 10, 900)


def test_other_profiles_and_fixed_repeats_do_not_race():
    assert _race("glove_grid", "smoke", "grid", {}, None, None, None) is None
    assert _race("glove_grid", "paper", "grid", {}, None, None, None) is None
    sets = {}
    assert _race("glove_grid", "quick", "grid", sets, "4", None, None) is None
    assert sets == {"repeats": "4"}  # --repeats N is --set repeats=N
    assert _race("glove_grid", "quick", "grid", {"repeats": "2"}, None, None, None) is None
    assert _race("nshot", "quick", "grid", {}, None, None, None) is None


def test_repeats_auto_without_a_budget_races_to_the_end():
    race = _race("glove_grid", "smoke", "grid", {}, "auto", None, 6)
    assert (race.n_max, race.budget_s) == (6, None)
    assert _race("glove_grid", "paper", "grid", {}, "auto", "2h", None).budget_s == 7200


@pytest.mark.parametrize(
    "space, search, sets, repeats, budget, max_repeats, message",
    [
        ("glove_grid", "grid", {}, "4", "15m", None, "--budget needs --repeats auto"),
        ("glove_grid", "grid", {"repeats": "2"}, None, None, 5, "--max-repeats needs --repeats auto"),
        ("glove_grid", "grid", {"repeats": "2"}, "3", None, None, "give the repeats once"),
        ("glove_grid", "grid", {}, "many", None, None, "bad --repeats 'many'"),
        ("nshot", "grid", {}, "auto", None, None, "--repeats auto applies to glove grids"),
        ("glove_grid", "optuna", {}, "auto", None, None, "--repeats auto applies to glove grids"),
        ("glove_grid", "grid", {}, "auto", None, 2, "--max-repeats=2 is out of range"),
        ("glove_grid", "grid", {}, "auto", "soon", None, "bad --budget 'soon'"),
    ],
)
def test_bad_racing_options(space, search, sets, repeats, budget, max_repeats, message):
    with pytest.raises(InputError, match=message.replace("(", r"\(")):
        _race(space, "quick", search, sets, repeats, budget, max_repeats)


CFG = {"epochs": 3, "n_frames": 2, "arch": "resnet18"}


def test_the_cost_model_starts_from_its_measured_epoch_and_then_learns_the_rate():
    cost = CostModel(0.5, relative_cost)
    assert cost(CFG) == pytest.approx(0.5 * relative_cost(CFG))
    assert per_epoch_units(CFG, relative_cost) == 2 * 2.0  # N frames x the network's cost
    cost.observe(CFG, 2 * relative_cost(CFG))  # it took 2 s per unit
    cost.observe(CFG, None)  # no time reported: ignored
    cost.observe(CFG, float("nan"))
    assert cost.rate == pytest.approx(2.0)
    with pytest.raises(ValueError):
        CostModel(0.0, relative_cost)


def test_the_first_pass_is_projected_against_the_budget():
    fits = first_pass_line(600, 2, 900, 42)
    assert "42 trial(s), projected 5m00s on 2 slot(s), within the budget of 15m00s" in fits
    over = first_pass_line(3600, 2, 900, 42)
    assert "projected 30m00s" in over and "more than the budget" in over and "'not run: budget'" in over
    assert "no budget" in first_pass_line(60, 1, None, 6)


def test_a_raced_sweep_shows_the_budget_left_in_place_of_an_eta(capsys):
    import time

    line = ProgressLine("val_top1", 140, {}, mode="plain", raced=True, deadline=time.monotonic() + 125)
    assert line._left().startswith("budget left 2m0")
    assert line._pending(7) == ""  # how many run is the racing's to decide: no pending count
    assert "racing" in ProgressLine("m", 5, {}, mode="plain", raced=True)._left()
    assert ProgressLine("m", 5, {}, mode="plain")._pending(3) == "3 pending, "


def test_the_first_rate_is_one_real_epoch_of_the_cheapest_trial(tiny_bundle, monkeypatch):
    """calibrate times the trial whose epoch costs the fewest units, and leaves torch's threads
    as it found them; the rate is its seconds per unit."""
    import torch

    from tactile_tune.orchestrator import budget
    from tactile_tune.search_spaces.base import TrialSpec
    from tactile_tune.trainables import glove

    base = {"lr": 1e-3, "batch_size": 4, "epochs": 2, "dropout": 0.0, "lr_period": 1e3, "seed": 0, "precision": "fp32"}
    cheap = TrialSpec("k/cheap", "s", 0, "r", {**base, "arch": "resnet10_v1", "n_frames": 1})
    dear = TrialSpec("k/dear", "s", 0, "r", {**base, "arch": "resnet18", "n_frames": 2})
    timed = []
    real = glove.epoch_seconds
    monkeypatch.setattr(glove, "epoch_seconds", lambda b, cfg: timed.append(cfg) or real(b, cfg))
    threads = torch.get_num_threads()
    rate, cfg = budget.calibrate([dear, cheap], tiny_bundle(2), relative_cost)
    assert torch.get_num_threads() == threads
    assert [c["arch"] for c in timed] == ["resnet10_v1"] and cfg["n_frames"] == 1
    assert 0 < rate < 60  # seconds per unit of a 16-sample epoch: finite and positive
