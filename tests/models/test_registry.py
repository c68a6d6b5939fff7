"""The model registry: what ``@register_model`` lists, builds and refuses."""

from __future__ import annotations

import pytest
import torch
import torch.nn as nn

from tactile_tune.errors import InputError
from tactile_tune.models import registry
from tactile_tune.models.registry import create_model, model_cost, model_names, register_model
from tactile_tune.models.resnet import ResNet
from tactile_tune.models.tactnet import TactNet2

GLOVE = ["resnet10_v1", "resnet18", "resnet18_3x3", "resnet50", "resnet50_3x3"]


def test_names_by_family():
    # The built-in networks of each family; a network registered later is listed beside them.
    glove, nshot = model_names("glove"), model_names("nshot")
    assert set(GLOVE) <= set(glove) and "tactnet2" in nshot and not set(glove) & set(nshot)
    assert model_names() == sorted(glove + nshot)


def meets_the_glove_contract(name: str) -> None:
    """What the glove trainable asks of a network (checkpoints.build_model): built from n_classes,
    n_frames and dropout, it maps (batch, N frames, 32, 32) maps to (batch, n_classes) scores."""
    for n_frames in (1, 3):
        net = create_model(name, n_classes=5, n_frames=n_frames, dropout=0.1).eval()
        assert isinstance(net, nn.Module) and any(p.requires_grad for p in net.parameters())
        assert net(torch.randn(2, n_frames, 32, 32)).shape == (2, 5)


@pytest.mark.parametrize("name", model_names("glove"))
def test_every_glove_network_meets_the_contract(name):
    meets_the_glove_contract(name)


def test_create_builds_the_registered_network_with_its_arguments():
    net = create_model("resnet10_v1", n_classes=5, n_frames=3)
    assert isinstance(net, ResNet) and net.n_frames == 3 and net.fc.out_features == 5
    assert isinstance(create_model("tactnet2", n_classes=6), TactNet2)


def test_unknown_name_is_one_line_naming_the_known():
    with pytest.raises(InputError) as e:
        create_model("resnet34")
    msg = str(e.value)
    assert "'resnet34'" in msg and "resnet10_v1" in msg and "tactnet2" in msg and "\n" not in msg


def test_a_second_builder_under_a_taken_name_is_refused():
    registry.load_builtin()  # the built-in builders are registered
    original = registry._MODELS["resnet18"]

    def resnet18() -> nn.Module:  # the same name as the baseline's builder
        return nn.Identity()

    with pytest.raises(ValueError, match="'resnet18' is registered twice"):
        register_model("glove", cost=2)(resnet18)
    assert registry._MODELS["resnet18"] is original  # the first registration stands
    assert isinstance(create_model("resnet18", n_classes=3), ResNet)


def test_a_glove_network_states_its_cost_and_the_grid_weighs_trials_by_it():
    from tactile_tune.search_spaces.glove_grid import relative_cost

    for bad in (None, 0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="a glove network states its cost"):
            register_model("glove", cost=bad)
    assert model_cost("resnet10_v1") == 1.0 and model_cost("resnet50") > model_cost("resnet18")
    cfg = {"epochs": 2, "n_frames": 3}
    assert relative_cost({**cfg, "arch": "resnet50"}) == 3 * 3 * model_cost("resnet50")
    with pytest.raises(InputError, match="unknown glove network 'tactnet2'"):
        model_cost("tactnet2")


def test_registering_the_same_builder_again_is_harmless():
    registry.load_builtin()
    builder = registry._MODELS["tactnet2"]
    before = model_names("nshot")
    assert register_model("nshot")(builder) is builder
    assert model_names("nshot") == before and before.count("tactnet2") == 1


def test_the_declared_networks_are_what_their_modules_register():
    # BUILTIN names the networks without importing torch; importing its modules must register
    # exactly those, each in its declared family and from its declared module.
    registry.load_builtin()
    builtin_modules = {module for _, module in registry.BUILTIN.values()}
    registered = {n: fn for n, fn in registry._MODELS.items() if fn.__module__ in builtin_modules}
    assert set(registered) == set(registry.BUILTIN)
    for name, (family, module) in registry.BUILTIN.items():
        assert registry._FAMILIES[name] == family and registered[name].__module__ == module
