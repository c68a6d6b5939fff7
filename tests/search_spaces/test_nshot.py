import hashlib
import json
import time

import pytest

from tactile_tune.errors import InputError
from tactile_tune.search_spaces.nshot import check_against_data, parse_shots, plan
from tactile_tune.search_spaces.nshot_search import search_plan
from tactile_tune.trials import draw_split


def test_splits_are_fixed_and_the_same_for_every_method():
    a = plan("paper", methods="OL-mean,NK", study="transfer")
    b = plan("paper", methods="all", study="transfer")
    assert len(a.trials) == 100 and a.trials[3].key == "nshot/split=3"
    assert [t.config["split"] for t in a.trials] == [t.config["split"] for t in b.trials]
    task, know = draw_split(3, 36)
    assert draw_split(3, 36) == (task, know)
    assert len(task) == 6 and len(know) == 30 and not set(task) & set(know)
    assert draw_split(4, 36)[0] != task


def test_shots_parsing():
    assert parse_shots("1,5,10", ()) == (1, 5, 10)
    assert parse_shots("1..4", ()) == (1, 2, 3, 4)
    with pytest.raises(InputError, match="bad --shots"):
        parse_shots("one", ())
    with pytest.raises(InputError, match="out of range"):
        parse_shots("0,1", ())


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"methods": "OL-max"}, "unknown method 'OL-max'"),
        ({"splits": 0}, "--splits=0 is out of range"),
        ({"runs": -1}, "--runs=-1 is out of range"),
        ({"sets": {"knowledge_epochs": "0"}}, "knowledge_epochs=0 is out of range"),
        ({"sets": {"colour": "1"}}, "unknown --set key 'colour'"),
        ({"profile": "huge"}, "unknown profile 'huge'"),
    ],
)
def test_bad_plans(kwargs, message):
    with pytest.raises(InputError, match=message):
        plan(**kwargs)


def test_shot_values_are_counted_before_they_are_built():
    # 1..300000 was built and deduplicated in quadratic time: minutes of CPU, no output.
    start = time.perf_counter()
    for spec in ("1..300000", "1..100000000000000", ",".join(map(str, range(1, 1002)))):
        with pytest.raises(InputError, match=r"has more than 1000 values$"):
            parse_shots(spec, ())
    assert time.perf_counter() - start < 0.5
    assert parse_shots("1..1000", ()) == tuple(range(1, 1001))
    with pytest.raises(InputError, match=r"^bad --shots '1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,1\.\.\.': expected"):
        parse_shots(",".join(map(str, range(1, 30))) + ",x", ())


@pytest.mark.parametrize("key", ["splits", "runs"])
def test_splits_and_runs_are_bounded(key):
    # A trial is planned per split (and R draws per trial): 10**9 of them would not fit in memory.
    with pytest.raises(InputError, match=rf"^--{key}=5000 is out of range: must be <= 1000$"):
        plan("quick", **{key: 5000})
    with pytest.raises(InputError, match=rf"^--{key}=5000 is out of range: must be <= 1000$"):
        search_plan("quick", {"method": "OL"}, 1, 5, "tpe", "fifo", **{key: 5000})
    assert len(plan("quick", splits=1000, study="transfer").trials) == 1000


def test_data_limits():
    p = plan("quick", shots="1,99")
    with pytest.raises(InputError, match="--shots 99 is too large"):
        check_against_data(p, 36, 99)
    with pytest.raises(InputError, match="at least 8"):
        check_against_data(plan("quick"), 6, 100)
    with pytest.raises(InputError, match=r"at least 8 \(6 task and 2 knowledge classes per split\)"):
        check_against_data(plan("quick"), 7, 100)  # one knowledge class: the Siamese twin fails on it
    check_against_data(plan("quick"), 8, 100)
    check_against_data(plan("quick", shots="1,99"), 36, 100)


def test_plans_are_the_ones_recorded_sweeps_were_built_from():
    # Digests of the plans built before the split draw moved to tactile_tune.trials.
    def digest(p):
        rows = [[t.key, t.study, t.repeat, t.run_name, t.config, list(t.read_at)] for t in p.trials]
        return hashlib.sha1(json.dumps(rows, default=str).encode()).hexdigest()[:16]

    # Re-pinned on 2026-12-17: the transfer trials gained l2_grid, l2_epochs and nk_steps (OL's
    # default L2 searched on the knowledge set, NK's step floor), and `all` adds the efficiency study;
    # again the same day for quick's NK floor, 40 -> 160 steps (studies/nk_budget.py), and for quick's
    # 6 efficiency splits (the bootstrap interval needs 5). Smoke's is unchanged.  Re-pinned on
    # 2026-12-25, smoke's too: every trial gained nk_search_episodes (NK's learning rate scored
    # over 5 knowledge episodes in quick and paper, 2 in smoke, where it was one).
    assert digest(plan("quick", threads=1)) == "fa19a9a9615d5924"
    assert digest(plan("quick", threads=1, study="transfer")) == "b131bcc6fbf98d7b"
    assert digest(plan("smoke", methods="OL-mean,NN", shots="1,3", threads=2)) == "ba049c1ed208e21f"


def test_the_efficiency_study_is_ol_mean_against_nk_up_to_80_shots():
    eff = plan("paper", study="efficiency")
    assert len(eff.trials) == 100 and eff.study == "efficiency"
    t = eff.trials[7]
    assert (t.key, t.study, t.config["study"], t.config["split"]) == (
        "nshot/efficiency/split=7",
        "efficiency",
        "efficiency",
        7,
    )
    assert t.config["methods"] == ["OL-mean", "NK"] and t.config["s_factors"] == []
    assert t.config["shots"][0] == 1 and t.config["shots"][-1] == 80 and len(t.config["shots"]) >= 15
    assert t.config["runs"] == 10 and eff.options["max_shot"] == 80
    quick = plan("quick", study="efficiency")
    assert [t.config["shots"] for t in quick.trials] == [[1, 2, 5, 10, 20, 40, 80]] * 6
    # `all` is both studies, keys apart; the transfer study's options do not shape the efficiency one.
    both = plan("quick", methods="OL,NN", shots="1,3", splits=1, runs=3)
    assert [t.key for t in both.trials] == ["nshot/split=0"] + [f"nshot/efficiency/split={i}" for i in range(6)]
    assert both.trials[1].config["methods"] == ["OL-mean", "NK"] and both.trials[1].config["runs"] == 2
    assert both.options["max_shot"] == 80
    # m = 100 samples a class leave >= 20 queries at n = 80; fewer samples refuse the plan.
    check_against_data(quick, 36, 100)
    with pytest.raises(
        InputError,
        match="^the efficiency study's n 80 is too large: the smallest class has 80 samples, so n can be at most 79$",
    ):
        check_against_data(quick, 36, 80)
    check_against_data(plan("quick", study="transfer"), 36, 80)
    with pytest.raises(InputError, match="at most 79; --study transfer runs without the efficiency study$"):
        check_against_data(plan("quick"), 36, 80)
    with pytest.raises(InputError, match="unknown study 'curve' for nshot; known: transfer, efficiency, all"):
        plan(study="curve")


def test_l2_is_searched_unless_set():
    cfg = plan("quick", study="transfer").trials[0].config
    assert "l2" not in cfg and cfg["l2_grid"] == [1e-5, 1e-4, 1e-3, 1e-2] and cfg["l2_epochs"] == 2
    fixed = plan("quick", sets={"l2": "0.003"}).trials
    assert all(t.config["l2"] == 0.003 and t.config["l2_grid"] == [] for t in fixed)


def test_registering_a_method_leaves_every_plan_as_it_was(monkeypatch):
    # The default plan once ran every registered method: one more method changed the digest of
    # every recorded default sweep, and each --resume was refused.  A profile names its methods.
    from tactile_tune.methods import registry
    from tactile_tune.methods.base import FewShotMethod
    from tactile_tune.search_spaces.nshot import PROFILES, STUDIES

    def digests():
        return {
            (profile, study, methods): plan(profile, methods=methods, study=study, threads=1).digest()
            for profile in PROFILES
            for study in (*STUDIES, "all")
            for methods in (None, "all", "OL-mean,NK")
        }

    before = digests()
    registry.load_builtin()
    monkeypatch.setattr(registry, "_METHODS", dict(registry._METHODS))  # a scratch registry

    @registry.register_method
    class Median(FewShotMethod):  # never built: a plan only names it
        name = "OL-median"

        def fit(self, support_x, support_y):  # pragma: no cover
            raise AssertionError

        def predict(self, query_x):  # pragma: no cover
            raise AssertionError

    assert "OL-median" in registry.method_names()
    assert digests() == before
    named = plan("smoke", methods="OL-median,NK", study="transfer")
    assert named.trials[0].config["methods"] == ["OL-median", "NK"]
