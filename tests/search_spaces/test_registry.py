"""The contract every registered search space meets (as tests/methods/test_contract.py does for
the methods), and the registry that the CLI, the reports, compare, space files and rerun ask."""

import dataclasses
import json
from types import SimpleNamespace

import pytest

from tactile_tune import reports
from tactile_tune.errors import InputError
from tactile_tune.orchestrator import rerun
from tactile_tune.reports import compare
from tactile_tune.search_spaces import registry as spaces
from tactile_tune.search_spaces import user
from tactile_tune.search_spaces.base import SweepPlan
from tactile_tune.search_spaces.registry import Space, all_spaces, get_space, register_space

NAMES = list(all_spaces())
# What the CLI passes every space's plan, given or not (its --methods, --shots, --splits, --runs).
CLI_OPTIONS = {"methods": None, "shots": None, "splits": None, "runs": None}
# The --set a space's search cannot do without; a space missing here searches with none.
SEARCH_SETS = {"nshot": {"method": "OL-mean"}}


@pytest.fixture
def registry(monkeypatch):
    """The registry as it is, restored after the test: what a test registers ends with it."""
    monkeypatch.setattr(spaces, "_SPACES", dict(all_spaces()))


def test_the_papers_spaces_are_registered_first():
    assert NAMES[:2] == ["glove_grid", "nshot"]


@pytest.mark.parametrize("name", NAMES)
def test_a_space_has_what_the_interface_requires(name):
    space = get_space(name)
    assert isinstance(space, Space) and space.name == name
    assert space.summary and space.trainable and space.required
    for hook in (
        space.plan,
        space.studies,
        space.profiles,
        space.prepare,
        space.report,
        space.compare_cells,
        space.space_file,
        space.check_settings,
        space.rerun_options,
    ):
        assert callable(hook)
    assert all(isinstance(p, str) for p in space.precisions) and "auto" in space.precisions
    assert all(len(rule) == 4 and isinstance(rule[0], type) for rule in space.settable.values())
    for hook in (space.best_trials, space.check_data, space.check_record):
        assert hook is None or callable(hook)


@pytest.mark.parametrize("name", NAMES)
def test_its_studies_and_profiles_are_listed(name):
    space = get_space(name)
    studies = space.studies()
    assert studies and all(isinstance(s, str) and s for s in studies)
    profiles = space.profiles()
    assert {"smoke", "quick", "paper"} <= set(profiles)  # the CLI's --profile
    for key, profile in profiles.items():
        assert profile.name == key and profile.description


@pytest.mark.parametrize("name", NAMES)
def test_every_study_plans_on_the_smoke_profile(name):
    space = get_space(name)
    for study in space.studies():
        plan = space.plan(study=study, profile="smoke", sets={}, threads=1, **CLI_OPTIONS)
        assert isinstance(plan, SweepPlan) and plan.search is None
        assert (plan.space, plan.profile) == (name, "smoke")
        assert plan.trials and plan.total == len(plan.trials)
        assert len({t.key for t in plan.trials}) == len(plan.trials)


@pytest.mark.parametrize("name", NAMES)
def test_the_configs_it_records_pass_the_checks_of_rerun(name):
    space = get_space(name)
    plan = space.plan(profile="smoke", **CLI_OPTIONS)
    for trial in plan.trials:
        spec = json.loads(json.dumps({**trial.config, "key": trial.key, "run_name": trial.run_name}))
        assert rerun._recorded_config("trial", json.dumps(spec), name) == spec
        assert isinstance(space.rerun_options(dict(plan.options), spec), dict)


@pytest.mark.parametrize("name", NAMES)
def test_a_search_plans_on_the_smoke_profile(name):
    space = get_space(name)
    if space.search_plan is None:
        pytest.skip(f"{name} has no search")
    assert callable(space.best_trials) and space.study_with_search.startswith("--study does not apply")
    plan = space.search_plan("smoke", dict(SEARCH_SETS.get(name, {})), 1, 3, "tpe", "fifo", **CLI_OPTIONS)
    assert plan.space == name and plan.search is not None and plan.search.trials == 3
    assert plan.search.params  # something is searched


def test_each_space_file_trainable_names_one_space():
    trainables = [sp.trainable for sp in all_spaces().values()]
    assert len(set(trainables)) == len(trainables)


def test_an_unknown_space_keeps_its_message():
    with pytest.raises(InputError, match=rf"^unknown search space 'banana'; known: {', '.join(NAMES)}$"):
        get_space("banana")


@pytest.mark.usefixtures("registry")
def test_a_name_registered_twice_is_refused():
    for name in NAMES:
        with pytest.raises(ValueError, match=f"^search space '{name}' is registered twice$"):
            register_space(dataclasses.replace(get_space(name)))
    assert list(all_spaces()) == NAMES
    assert register_space(get_space("nshot")) is get_space("nshot")  # the same space again is no second name


@pytest.mark.usefixtures("registry")
def test_a_registered_space_is_what_every_entry_point_asks(tmp_path):
    def space_file(spec, path, threads, sets):
        return SweepPlan("toy", spec["name"], "smoke", [], description=f"from {path.name}")

    toy = register_space(
        dataclasses.replace(
            get_space("glove_grid"),
            name="toy",
            trainable="toy",
            space_file=space_file,
            report=lambda rec, out: ("the toy's report", []),
            compare_cells=lambda rec: (("toy key",), {("a",): {}}),
        )
    )
    assert get_space("toy") is toy and list(all_spaces()) == [*NAMES, "toy"]
    path = tmp_path / "s.yaml"
    path.write_text("trainable: toy\nname: mine\n")
    plan = user.load(path)
    assert (plan.space, plan.study, plan.description) == ("toy", "mine", "from s.yaml")
    assert plan.options["space_file"] == "trainable: toy\nname: mine\n"
    path.write_text("trainable: svm\n")
    with pytest.raises(InputError, match=r"^unknown trainable 'svm' in s.yaml; known: glove, nshot, toy$"):
        user.load(path)
    assert reports.builder("toy")(None, tmp_path) == ("the toy's report", [])
    assert compare.cells(SimpleNamespace(space="toy")) == (("toy key",), {("a",): {}})


def test_a_record_of_an_unregistered_space_is_refused_by_name():
    rec = SimpleNamespace(space="driver_scale")
    with pytest.raises(InputError, match=r"^cannot compare sweeps of search space 'driver_scale'$"):
        compare.cells(rec)
    with pytest.raises(InputError, match=rf"^no report for search space 'driver_scale'; known: {', '.join(NAMES)}$"):
        reports.builder("driver_scale")
