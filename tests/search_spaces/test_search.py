"""A search's distributions: bad ones are refused as written, and they reach Ray Tune as written."""

import pytest

from tactile_tune.errors import InputError
from tactile_tune.search_spaces.search import Dist


@pytest.mark.parametrize(
    "kind, args, message",
    [
        ("loguniform", (0, 1), "need 0 < low < high"),
        ("uniform", (2, 1), "need low < high"),
        ("choice", (), "at least one value"),
        ("normal", (0, 1), "unknown distribution"),
        ("uniform", ("a", 1), "must be numbers"),
    ],
)
def test_bad_distributions_are_refused(kind, args, message):
    with pytest.raises(InputError, match=message):
        Dist(kind, args)


def test_randint_is_inclusive_as_written():
    d = Dist("randint", (1, 3)).to_tune()
    assert (d.lower, d.upper) == (1, 4)
