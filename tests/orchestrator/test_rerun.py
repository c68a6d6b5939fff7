"""``rerun``: a recorded config that is damaged is refused, naming the key, before Ray starts."""

import json
from types import SimpleNamespace

import pytest

from tactile_tune.errors import InputError
from tactile_tune.orchestrator import rerun as rerun_module
from tactile_tune.search_spaces import glove_grid, nshot
from tactile_tune.trials import BEST_SEED_BASE

GLOVE = glove_grid.plan("lr", "smoke", {}).trials[0]
NSHOT = nshot.plan("smoke").trials[0]


def _spec(trial):
    return {**trial.config, "key": trial.key, "run_name": trial.run_name}


def _rerun(monkeypatch, tmp_path, space, spec):
    """``rerun`` on a stand-in store holding one trial with this config tag (no MLflow here)."""

    def get_run(run_id):
        if run_id == "trial":
            tags = {
                "tactile_tune.role": "trial",
                "mlflow.parentRunId": "sweep",
                "tactile_tune.config": spec if isinstance(spec, str) else json.dumps(spec),
            }
        else:
            tags = {
                "tactile_tune.space": space,
                "tactile_tune.profile": "smoke",
                "tactile_tune.data": "synthetic",
                "tactile_tune.options": "{}",
            }
        return SimpleNamespace(data=SimpleNamespace(tags=tags, metrics={}), info=SimpleNamespace(run_name=run_id))

    monkeypatch.setattr(rerun_module, "open_store", lambda uri: ("sqlite:///x.db", SimpleNamespace(get_run=get_run)))
    monkeypatch.setattr(rerun_module, "_run_once", lambda *a: pytest.fail("the damaged config ran"))
    return rerun_module.rerun("trial", None, None, 1e-6, tmp_path)


DAMAGED = [
    ("glove_grid", lambda s: s.pop("key"), "key 'key' is missing"),
    ("glove_grid", lambda s: s.pop("lr"), "key 'lr' is missing"),
    ("glove_grid", lambda s: s.update(n_frames="3"), "n_frames='3' is not int"),
    ("glove_grid", lambda s: s.update(epochs=2.5), "epochs=2.5 is not int"),
    ("glove_grid", lambda s: s.update(epochs=True), "epochs=True is not int"),
    ("glove_grid", lambda s: s.update(epochs=-3), "epochs=-3 is out of range: must be >= 1"),
    ("glove_grid", lambda s: s.update(dropout=2.0), "dropout=2.0 is out of range: must be <= 0.99"),
    ("glove_grid", lambda s: s.update(arch="vgg16"), "unknown model 'vgg16'"),
    ("glove_grid", lambda s: s.update(seed=None), "seed=None is not int"),
    ("glove_grid", lambda s: s.update(seed=-1), "seed=-1 is out of range: must be >= 0"),
    ("nshot", lambda s: s.pop("feature_dim"), "key 'feature_dim' is missing"),
    ("nshot", lambda s: s.update(knowledge_lr=0), "knowledge_lr=0 is out of range: must be > 0"),
    ("nshot", lambda s: s.update(precision="fp16"), "unknown precision 'fp16'"),
]


@pytest.mark.parametrize("space, damage, message", DAMAGED, ids=[d[2] for d in DAMAGED])
def test_a_damaged_config_is_refused_naming_the_key(monkeypatch, tmp_path, space, damage, message):
    spec = _spec(GLOVE if space == "glove_grid" else NSHOT)
    damage(spec)
    with pytest.raises(InputError) as e:
        _rerun(monkeypatch, tmp_path, space, spec)
    assert str(e.value).startswith(f"run trial's recorded config (tactile_tune.config) is damaged: {message}")
    assert list(tmp_path.iterdir()) == []  # refused before any data was made


def test_a_config_that_is_not_json_is_refused(monkeypatch, tmp_path):
    with pytest.raises(InputError, match=r"recorded config \(tactile_tune.config\) is not valid JSON"):
        _rerun(monkeypatch, tmp_path, "glove_grid", '{"key": ')


@pytest.mark.parametrize("trial", [GLOVE, NSHOT], ids=["glove_grid", "nshot"])
def test_the_configs_a_sweep_records_pass(trial):
    spec = _spec(trial)
    assert rerun_module._recorded_config("trial", json.dumps(spec), trial.key.split("/")[0]) == spec


def test_a_searched_or_confirmation_trial_passes_with_its_own_seed():
    """A searched trial's seed is drawn below trials.BEST_SEED_BASE, a confirmation's counts from
    it: both above the range of --set seed, the grid's base, and both rerun."""
    best = glove_grid.best_trials({**GLOVE.wire(), "value": "lr=0.01"}, 1)[0]
    for spec in ({**_spec(GLOVE), "seed": BEST_SEED_BASE - 1}, best.wire()):
        assert spec["seed"] > glove_grid.SETTABLE["seed"][2]
        assert rerun_module._recorded_config("trial", json.dumps(spec), "glove_grid") == spec
