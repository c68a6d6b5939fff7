"""The checkpoint format both sides of a trial read (tactile_tune/checkpoints.py): what a
glove or nshot trial writes comes back as it was, and a file holding pickled objects is
refused, not run."""

import json

import numpy as np
import pytest
import torch

from tactile_tune import checkpoints as ck
from tactile_tune.models.tactnet import tactnet2

CFG = {
    "arch": "resnet10_v1",
    "lr": 1e-3,
    "epochs": 1,
    "batch_size": 8,
    "dropout": 0.2,
    "n_frames": 2,
    "lr_period": 1000.0,
    "seed": 0,
}


@pytest.fixture(scope="module")
def trained():
    """A glove network, its optimiser and schedule after one step (one step, shared: it is the
    slow part)."""
    torch.manual_seed(0)
    model = ck.build_model(CFG, 5)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    sched = torch.optim.lr_scheduler.StepLR(opt, 1)
    x, y = torch.rand(2, CFG["n_frames"], 32, 32), torch.tensor([0, 1])
    torch.nn.functional.cross_entropy(model(x), y).backward()
    opt.step()
    sched.step()
    return model.eval(), opt, sched


def test_a_glove_state_round_trips_model_optimiser_schedule_and_epoch(tmp_path, trained):
    model, opt, sched = trained
    ck.save_glove_state(tmp_path, model, opt, sched, epoch=3)
    state = ck.load_glove_state(tmp_path)
    assert state["epoch"] == 3 and "scaler" not in state
    assert state["sched"]["last_epoch"] == sched.state_dict()["last_epoch"] == 1
    assert state["optim"]["state"][0]["step"] == opt.state_dict()["state"][0]["step"]
    # The model the tracking side rebuilds from the config computes what the trial's did.
    again = ck.load_glove_model(tmp_path, CFG, 5).eval()
    x = torch.rand(3, 2, 32, 32)
    with torch.no_grad():
        assert torch.equal(again(x), model(x))


def test_a_loss_scaler_is_saved_only_where_there_is_one(tmp_path, trained):
    model, opt, sched = trained
    scaler = torch.amp.GradScaler("cpu", init_scale=128.0)
    ck.save_glove_state(tmp_path, model, opt, sched, epoch=1, scaler=scaler)
    assert ck.load_glove_state(tmp_path)["scaler"]["scale"] == 128.0


def test_a_config_that_does_not_fit_the_weights_is_refused(tmp_path, trained):
    model, opt, sched = trained
    ck.save_glove_state(tmp_path, model, opt, sched, epoch=1)
    with pytest.raises(RuntimeError, match="size mismatch"):
        ck.load_glove_model(tmp_path, {**CFG, "n_frames": 3}, 5)


def test_the_final_files_hold_the_confusion_and_per_class_accuracy(tmp_path):
    cm = np.array([[3, 1, 0], [0, 0, 0], [2, 0, 2]])
    ck.write_glove_final(tmp_path, cm, ("a", "b", "c"))
    assert np.array_equal(np.load(tmp_path / ck.CONFUSION_FILE, allow_pickle=False), cm)
    per_class = json.loads((tmp_path / ck.PER_CLASS_FILE).read_text())
    assert per_class == {"a": 0.75, "b": None, "c": 0.5}  # a class with no test sample: no accuracy


def test_a_pickled_object_in_a_state_file_is_refused(tmp_path):
    torch.save({"model": {}, "epoch": 1, "payload": _Unsafe()}, tmp_path / ck.STATE_FILE)
    with pytest.raises(Exception, match="Weights only load failed"):
        ck.load_glove_state(tmp_path)
    assert not _Unsafe.loaded


def test_a_knowledge_network_and_its_twin_round_trip(tmp_path):
    torch.manual_seed(1)
    net, twin = tactnet2(6, feature_dim=32).eval(), tactnet2(6, feature_dim=32).eval()
    ck.save_knowledge(tmp_path, net, twin)
    w = ck.load_knowledge(tmp_path)
    assert set(w) == {"model", "siamese"}
    again = ck.knowledge_net(w["model"], feature_dim=32).eval()
    assert again.ol.out_features == 6  # as wide as the saved output layer
    x = torch.rand(2, 64, 4, 4)  # (batch, time, the 4x4 skin)
    with torch.no_grad():
        assert torch.equal(again(x), net(x))
    ck.save_knowledge(tmp_path, net, None)
    assert ck.load_knowledge(tmp_path)["siamese"] is None


class _Unsafe:
    loaded = False

    def __reduce__(self):
        return (_Unsafe._mark, ())

    @staticmethod
    def _mark():
        _Unsafe.loaded = True
        return None


def test_the_model_a_config_builds_follows_its_fusion():
    assert ck.build_model(CFG, 5).fuse is not None  # no key: STAG's head, as recorded trials had
    assert ck.build_model({**CFG, "fusion": "mean"}, 5).fuse is None
