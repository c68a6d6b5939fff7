from __future__ import annotations

import pytest

from tactile_tune.errors import InputError
from tactile_tune.methods import create_method, method_class, method_names, parse_methods, register_method, registry
from tactile_tune.methods.base import FewShotMethod

PAPER_ORDER = ["NK", "NN", "Siamese", "OL-FCL", "OL", "OL-opt", "OL-mean", "ProtoNet", "SimpleShot"]


def test_names_in_table_order():
    # The built-in methods first, in Table I's order; a method registered later follows them.
    names = method_names()
    assert names[: len(PAPER_ORDER)] == PAPER_ORDER and sorted(names[len(PAPER_ORDER) :]) == names[len(PAPER_ORDER) :]


def test_unknown_method_lists_the_known(tiny_knowledge):
    with pytest.raises(InputError) as e:
        create_method("OL-median", tiny_knowledge)
    msg = str(e.value)
    assert "OL-median" in msg and "OL-mean" in msg and "\n" not in msg


def test_parse_all_and_lists():
    assert parse_methods("all") == method_names()
    assert parse_methods(" ALL ") == method_names()
    assert parse_methods("OL-mean,NK") == ["OL-mean", "NK"]
    assert parse_methods("ol-mean, nk ,OL-mean") == ["OL-mean", "NK"]


@pytest.mark.parametrize("spec", ["", ",", "OL-mean,bogus"])
def test_parse_rejects(spec):
    with pytest.raises(InputError):
        parse_methods(spec)


def test_a_second_class_under_a_taken_name_is_refused():
    original = method_class("NN")

    class OtherNN(FewShotMethod):  # a different class under the paper's name "NN"
        name = "NN"

        def fit(self, support_x, support_y):  # pragma: no cover - never built
            raise AssertionError

        def predict(self, query_x):  # pragma: no cover - never built
            raise AssertionError

    with pytest.raises(ValueError, match="'NN' is registered twice"):
        register_method(OtherNN)
    assert method_class("NN") is original  # the first registration stands
    assert method_names().count("NN") == 1


def test_the_declared_methods_are_what_their_modules_register():
    # BUILTIN names the methods and their knobs without importing torch; each class its module
    # registers must declare the same hparams and unsearched knobs, and no built-in is undeclared.
    registry.load_builtin()
    modules = {d.module for d in registry.BUILTIN.values()}
    registered = {n: c for n, c in registry._METHODS.items() if c.__module__ in modules}
    assert set(registered) == set(registry.BUILTIN)
    for name, declared in registry.BUILTIN.items():
        cls = registered[name]
        assert cls.__module__ == declared.module
        assert tuple(cls.hparam_names) == declared.hparams
        assert tuple(getattr(cls, "unsearched", ())) == declared.unsearched
