"""The ETA's arithmetic and the progress line's modes (Ray's Trial objects are stand-ins)."""

from types import SimpleNamespace

from tactile_tune.orchestrator.progress import Eta, ProgressLine, duration
from tactile_tune.search_spaces.registry import get_space


def test_eta_weighs_what_is_left_by_its_cost():
    eta = Eta({"a": 1.0, "b": 1.0, "c": 4.0, "d": 2.0})
    assert eta.seconds_left(0.0, 2) is None  # nothing finished: no rate yet
    eta.start("a", 0.0)
    eta.start("b", 0.0)
    eta.end("a", 10.0, finished=True)  # 10 s for 1 unit
    eta.start("c", 10.0)
    # b: 1 unit = 10 s, 12 s in: nothing left of it; c: 40 s, 2 s in: 38; d pending: 20.
    assert eta.seconds_left(12.0, 2) == (38.0 + 20.0) / 2
    eta.end("b", 12.0, finished=False)  # a failure is no measure of the rate
    assert eta.spent == 10.0 and eta.units == 1.0


def test_eta_ignores_trials_skipped_as_finished_before():
    eta = Eta({"a": 1.0, "b": 1.0}, skip=frozenset({"a"}))
    eta.start("a", 0.0)
    eta.end("a", 0.1, finished=True)  # a resumed sweep skips it in no time
    assert eta.units == 0.0 and eta.seconds_left(1.0, 1) is None


def test_a_search_whose_trials_are_not_planned_counts_one_unit_each():
    eta = Eta({}, total=4)
    eta.start("x", 0.0)
    eta.start("y", 0.0)
    eta.end("x", 10.0, finished=True)
    # y should be done by now (10 s a unit); two trials not started yet: 20 s over 2 slots.
    assert eta.seconds_left(12.0, 2) == 10.0


def test_costs_are_each_space_s_glove_s_model_and_one_a_split_for_nshot():
    small = {"epochs": 3, "n_frames": 1, "arch": "resnet10_v1"}
    glove, nshot = get_space("glove_grid").cost, get_space("nshot").cost
    assert glove({**small, "n_frames": 3}) == 3 * glove(small)
    assert glove({**small, "arch": "resnet50"}) > glove(small)
    assert nshot({"split": 0}) == nshot({"split": 1, "shots": [1, 80]}) == 1.0
    assert [duration(s) for s in (None, 38, 245, 3720)] == ["?", "38s", "4m05s", "1h02m"]


def _trial(tid, key, status="RUNNING"):
    return SimpleNamespace(trial_id=tid, status=status, config={"trial": {"key": key}})


def test_plain_lines_carry_the_eta_and_quiet_prints_nothing(capsys):
    for mode in ("plain", "quiet"):
        line = ProgressLine("val_top1", 2, {"k/a": 1.0, "k/b": 1.0}, mode=mode)
        a, b = _trial("1", "k/a"), _trial("2", "k/b")
        for t in (a, b):
            line.on_trial_start(0, [a, b], t)
        line.on_trial_result(0, [a, b], a, {"val_top1": 0.5})
        line.on_trial_complete(0, [a, b], a)
        line.on_trial_error(0, [a, b], b)
        out = capsys.readouterr().out.splitlines()
        if mode == "quiet":
            assert out == []
            continue
        assert len(out) == 2
        assert "1/2 done, 1 running, 0 pending, 0 failed | done: k/a" in out[0]
        assert "best val_top1 0.500 (k/a)" in out[0] and out[0].endswith("| ETA 0s")
        assert "1/2 done, 0 running, 0 pending, 1 failed | FAILED: k/b" in out[1]
