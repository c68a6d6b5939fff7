"""The slow tier's list of unit tests names tests that exist (a renamed one would otherwise
fall silently into the fast tier, and the e2e FAST list likewise out of it)."""

import re
from pathlib import Path

from tests.conftest import SLOW_UNITS, TESTS
from tests.e2e.conftest import FAST


def _defined(path: Path, name: str) -> bool:
    return re.search(rf"^def {re.escape(name)}\(", path.read_text(), re.MULTILINE) is not None


def test_every_listed_slow_unit_test_exists():
    for entry in SLOW_UNITS:
        rel, name = entry.split("::")
        assert not rel.startswith("e2e/"), entry  # e2e tests are slow by place already
        assert _defined(Path(TESTS) / rel, name), entry


def test_every_listed_fast_e2e_test_exists():
    for entry in FAST:
        rel, name = entry.split("::")
        assert _defined(Path(TESTS) / "e2e" / rel, name), entry
