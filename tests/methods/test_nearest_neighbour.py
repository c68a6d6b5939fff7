"""The Siamese method: without its twin network it is an input error, not a crash."""

from __future__ import annotations

import dataclasses

import pytest

from tactile_tune.errors import InputError
from tactile_tune.methods import create_method


def test_siamese_without_twin_is_an_input_error(fresh_knowledge, tiny_episode):
    sx, sy, _, _ = tiny_episode
    method = create_method("Siamese", dataclasses.replace(fresh_knowledge, siamese=None))
    with pytest.raises(InputError, match="Siamese"):
        method.fit(sx, sy)
