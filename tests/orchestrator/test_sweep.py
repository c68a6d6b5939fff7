"""A sweep's storage path: through a Ray Client it must be a URI, and a local one is made absolute."""

import pytest

from tactile_tune.errors import InputError
from tactile_tune.orchestrator.sweep import _storage_path


def test_storage_through_a_ray_client_must_be_a_uri(tmp_path):
    with pytest.raises(InputError, match="with a ray:// address, give --storage as a URI"):
        _storage_path(str(tmp_path), client=True)
    assert _storage_path("s3://bucket/tactile/", client=True) == "s3://bucket/tactile"
    assert _storage_path(str(tmp_path), client=False) == str(tmp_path.resolve())
