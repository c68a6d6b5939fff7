"""The one --set parser every space's plan and rerun's checks use."""

import pytest

from tactile_tune.errors import InputError
from tactile_tune.search_spaces.base import parse_setting, parse_settings

RULES = {"epochs": (int, 1, 1000, False), "lr": (float, 0.0, None, True), "arch": (str, None, None, False)}


def test_values_are_typed_by_their_rule_and_names_kept():
    assert parse_settings({"epochs": "5", "lr": "1e-3", "arch": "resnet18"}, RULES) == {
        "epochs": 5,
        "lr": 0.001,
        "arch": "resnet18",
    }
    assert parse_setting("arch", "anything", RULES["arch"]) == "anything"  # the space checks names


@pytest.mark.parametrize(
    "sets, message",
    [
        ({"colour": "1"}, r"^unknown --set key 'colour' for toy; known: epochs, lr, arch$"),
        ({"epochs": "0"}, r"^epochs=0 is out of range: must be >= 1$"),
        ({"epochs": "2.5"}, r"^bad value for epochs: '2.5' is not int$"),
        ({"lr": "0"}, r"^lr=0 is out of range: must be > 0$"),
        ({"lr": "nan"}, r"^bad value for lr: 'nan' is not a finite number$"),
    ],
)
def test_bad_values_are_one_line_errors(sets, message):
    with pytest.raises(InputError, match=message):
        parse_settings(sets, RULES, "toy")


def test_without_a_space_the_message_names_none():
    with pytest.raises(InputError, match=r"^unknown --set key 'x'; known: epochs, lr, arch$"):
        parse_settings({"x": "1"}, RULES)
