"""Trial identity, split draws and the config groups, pinned to what the code computed before
they moved to ``tactile_tune.trials``: a recorded sweep's keys, seeds and splits must not change."""

from tactile_tune.search_spaces import glove_grid, nshot, nshot_search
from tactile_tune.trials import BEST_SEED_BASE, TrialConfig, complete_spec, draw_split, inner_split, short_value


def _rest(n, *parts):
    return sorted(set(range(n)) - {c for p in parts for c in p})


def test_class_splits_are_the_recorded_draws():
    for (index, n), task in {
        (0, 36): [1, 12, 14, 16, 21, 34],
        (3, 36): [0, 5, 14, 16, 26, 28],
        (7, 36): [5, 10, 14, 16, 26, 27],
        (0, 30): [1, 4, 10, 14, 25, 28],
    }.items():
        assert draw_split(index, n) == (task, _rest(n, task))


def test_inner_splits_are_the_recorded_draws():
    for (n, split), val in {
        (36, 0): [2, 6, 19, 20, 27, 35],
        (36, 2): [3, 5, 12, 24, 33, 35],
        (40, 0): [2, 23, 27, 28, 32, 36],
    }.items():
        task, _ = draw_split(split, n)
        assert inner_split(n, split) == (_rest(n, task, val), val)
    assert inner_split(36) == inner_split(36, 0)


def test_searched_trials_keep_their_recorded_keys_seeds_and_names():
    glove = glove_grid.search_plan("smoke", {}, 1, 4, "tpe", "fifo").search.base
    spec = complete_spec({**glove, "lr": 0.00123456, "batch_size": 64, "dropout": 0.25, "n_frames": 2}, "abc123")
    assert (spec["key"], spec["seed"], spec["repeat"]) == ("glove_grid/search/abc123", 234056, 0)
    assert spec["run_name"] == "resnet10_v1 batch_size=64 dropout=0.25 lr=0.00123 n_frames=2"
    base = nshot_search.search_plan("smoke", {"method": "OL-mean"}, 1, 3, "tpe", "fifo").search.base
    spec = complete_spec({**base, "steps": 12, "s": 2.5}, "f00d_1")
    assert (spec["key"], spec["seed"], spec["value"]) == ("nshot/search/f00d_1", 554846, "s=2.5 steps=12")
    assert spec["run_name"] == "OL-mean s=2.5 steps=12"
    assert 0 <= spec["seed"] < BEST_SEED_BASE  # below the confirmation repeats' seeds


def test_short_value_spells_floats_to_three_digits_and_the_rest_as_is():
    assert [short_value(v) for v in (0.00123456, 2.5, 1e-5, 64, "resnet18")] == [
        "0.00123",
        "2.5",
        "1e-05",
        "64",
        "resnet18",
    ]


CFG = {
    "arch": "resnet18",
    "lr": 0.01,
    "study": "lr",
    "value": "lr=0.01",
    "aliases": ["dropout:0.4"],
    "repeat": 2,
    "seed": 2,
    "threads": 4,
    "read_at": [3],
    "space": "glove_grid",
    "searched": ["lr"],
    "key": "k",
    "run_name": "r",
}


def test_each_group_filter_keeps_the_order_and_drops_only_its_keys():
    tc = TrialConfig(CFG)
    assert list(tc.hyperparameters()) == ["arch", "lr"]
    assert list(tc.settings()) == ["arch", "lr", "threads"]
    assert list(tc.computation()) == ["arch", "lr", "repeat", "seed", "space", "searched"]
    assert list(tc.without_runtime()) == [k for k in CFG if k != "threads"]
    assert list(tc.params()) == [k for k in CFG if k != "run_name"]
    fresh = tc.fresh_repeat(5, 99)
    assert list(fresh) == [k for k in CFG if k not in ("key", "run_name", "repeat", "seed")] + ["repeat", "seed"]
    assert (fresh["repeat"], fresh["seed"]) == (5, 99)
    assert CFG["repeat"] == 2  # the wire dict itself is never changed


def test_plan_digests_through_without_runtime_are_the_recorded_ones():
    # Computed by the plan digest (``k != "threads"``) before the groups had names: a resume
    # of a sweep recorded then must still match.
    plans = {
        # glove quick re-pinned 2026-12-25: resnet18_3x3 joined its architecture study.
        "be8689ccaab81e81": glove_grid.plan("all", "quick", {}, threads=1),
        "a542985f06a4fb27": glove_grid.plan("all", "smoke", {}, threads=2),
        "5c22659f66402b9a": glove_grid.plan(
            "lr", "smoke", {"repeats": "2", "normalization": "paper", "fail_at_epoch": "2"}, threads=1
        ),
        # nshot re-pinned 2026-12-17: l2 searched on the knowledge set, NK's step floor, `all`
        # with the efficiency study (the search: its confirmation runs that protocol); an older
        # sweep's --resume gets the "different plan" error. Quick again the same day: NK's floor
        # 40 -> 160 steps, and 6 efficiency splits. Again 2026-12-25, smoke too: nk_search_episodes.
        "b3dfe56589d28013": nshot.plan("quick", threads=1),
        "b131ca8c57f2e9af": nshot.plan("quick", threads=1, study="transfer"),
        "c18c1b88e17316b3": nshot.plan("smoke", methods="OL-mean,NN", shots="1,3", threads=2),
        "d844bd5d4ba67791": glove_grid.search_plan("smoke", {}, 1, 4, "tpe", "fifo"),
        "f47cafa3b9b7d0b3": nshot_search.search_plan("smoke", {"method": "OL-mean"}, 1, 3, "tpe", "fifo"),
    }
    assert {d: p.digest() for d, p in plans.items()} == {d: d for d in plans}  # the one a resume checks


def test_a_searched_trial_gets_a_stable_identity_from_its_ray_id():
    spec = {"space": "glove_grid", "arch": "resnet10_v1", "searched": ["lr"], "lr": 0.000123456}
    a, b = complete_spec(spec, "abc123"), complete_spec(spec, "abc123")
    assert a == b and a["key"] == "glove_grid/search/abc123" and a["value"] == "lr=0.000123"
    assert complete_spec(spec, "abc124")["seed"] != a["seed"]
    grid = {"key": "k", "seed": 3}
    assert complete_spec(grid, "zzz") is grid  # a grid trial keeps its own key and seed


def test_the_inner_classes_split_split_0s_knowledge_classes_and_avoid_its_task_classes():
    task, know = draw_split(0, 36)
    inner_know, inner_val = inner_split(36)
    assert inner_split(36) == (inner_know, inner_val)  # a fixed draw
    assert len(inner_val) == 6 and len(inner_know) == 24
    assert sorted(inner_know + inner_val) == know
    assert not set(task) & set(inner_know + inner_val)
