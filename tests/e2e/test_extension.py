"""Adding a search space, a glove network and an n-shot method (``docs/design.md``, "Adding a
space, a network, a method"): each goes into a scratch copy of its registry, and its smoke
plan runs through the real CLI, on the session's Ray and a sqlite MLflow store."""

from __future__ import annotations

import dataclasses

import pytest
import ray.cloudpickle
from click.testing import CliRunner
from mlflow.tracking import MlflowClient

from tactile_tune.cli import main
from tactile_tune.methods import registry as methods
from tactile_tune.models import registry as models
from tactile_tune.search_spaces import registry as spaces
from tests import extension_toys as toys


@pytest.fixture
def scratch(monkeypatch, tmp_path, ray_address, data_cache):
    """Scratch registries holding the built-ins, the toy network and the toy method; the
    test's store in ``tmp_path``.  What it registers ends with the test."""
    models.load_builtin(), methods.load_builtin(), spaces.all_spaces()  # the built-ins, loaded
    for module, names in (
        (models, ("_MODELS", "_FAMILIES", "_COSTS")),
        (methods, ("_METHODS",)),
        (spaces, ("_SPACES",)),
    ):
        for name in names:
            monkeypatch.setattr(module, name, dict(getattr(module, name)))
    toys.register()
    # The workers get the toys' trainables by value: on CI's session Ray a worker could not
    # import ``tests`` (cloudpickle's documented switch, as Ray vendors it).
    ray.cloudpickle.register_pickle_by_value(toys)
    monkeypatch.chdir(tmp_path)
    (tmp_path / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    yield tmp_path
    ray.cloudpickle.unregister_pickle_by_value(toys)


def _run(*args) -> str:
    r = CliRunner().invoke(main, list(args), catch_exceptions=False)
    assert r.exit_code == 0, r.output
    assert "MLflow write failed" not in r.output
    return r.output


def _trials(tmp_path, experiment: str) -> list:
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp = client.get_experiment_by_name(experiment)
    runs = client.search_runs([exp.experiment_id])
    return [r for r in runs if r.data.tags["tactile_tune.role"] == "trial"]


def _wrapped(name: str, trainable) -> spaces.Space:
    """The built-in space with its trainable run through ``trainable``, which registers the toys
    in the worker first (a network or method in the package is registered there already)."""
    space = spaces.get_space(name)

    def prepare(plan, data, cache):
        return dataclasses.replace(space.prepare(plan, data, cache), trainable=trainable)

    return dataclasses.replace(space, prepare=prepare)


def test_a_new_space_runs_its_smoke_plan_and_reports(scratch):
    spaces.register_space(toys.SPACE)
    assert "search space scratch" in _run("list")
    out = _run("run", "scratch", "--profile", "smoke", "--progress", "plain")
    assert "4 of 4 trials finished" in out
    kids = _trials(scratch, "scratch")
    # the identity comes from TrialSpec, though the configs hold neither study nor repeat
    assert sorted((k.data.tags["tactile_tune.study"], k.data.tags["tactile_tune.repeat"]) for k in kids) == [
        ("x", "0"),
        ("x", "0"),
        ("x", "1"),
        ("x", "1"),
    ]
    assert all("score" in k.data.metrics for k in kids)
    _run("report", "scratch", "--out", "rep", "--no-log")
    text = (scratch / "rep" / "report.md").read_text()
    # each x: two repeats, scores -(x - 1)^2 + 0.01 * seed for seeds 0 and 1
    assert "| 0.5 | -0.245 | 2 |" in text and "| 1.5 | -0.245 | 2 |" in text


def test_a_new_glove_network_trains_through_the_glove_trainable(scratch):
    spaces._SPACES["glove_grid"] = _wrapped("glove_grid", toys.glove_trial)
    assert "tiny_cnn" in _run("list")
    out = _run("run", "glove_grid", "--profile", "smoke", "--study", "lr", "--set", "arch=tiny_cnn", "--name", "tiny")
    kids = _trials(scratch, "glove_grid")
    assert kids and all(k.data.params["arch"] == "tiny_cnn" and k.info.status == "FINISHED" for k in kids)
    assert f"{len(kids)} of {len(kids)} trials finished" in out
    assert all(0.0 <= k.data.metrics["test_top1"] <= 1.0 for k in kids)


def test_a_new_method_is_evaluated_beside_the_built_in_ones(scratch):
    spaces._SPACES["nshot"] = _wrapped("nshot", toys.nshot_trial)
    assert "NearestMean" in _run("list")
    out = _run(
        "run", "nshot", "--profile", "smoke", "--study", "transfer", "--methods", "NearestMean,NN", "--splits", "1"
    )
    assert "1 of 1 trials finished" in out and "NearestMean" in out
    (kid,) = _trials(scratch, "nshot")
    accs = {k: v for k, v in kid.data.metrics.items() if k.startswith("acc_NearestMean")}
    assert accs and all(0.0 <= v <= 1.0 for v in accs.values())
