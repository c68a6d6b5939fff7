"""The driver's glove bundle: a damaged K-means cache is fitted again, with a warning, and rewritten."""

import numpy as np
import pytest

from tactile_tune.frames import ClusterSelection, FramePools
from tests.frame_toys import toy_frames


@pytest.fixture
def toy():
    """The toy set of tests/frame_toys.py: 4 recordings x 30 frames, two grasp styles each."""
    return toy_frames()


@pytest.mark.parametrize("damage", ["truncated", "empty", "text", "other frames"])
def test_a_damaged_kmeans_cache_is_fitted_again_with_a_warning(toy, tmp_path, capsys, damage):
    from types import SimpleNamespace

    from tactile_tune.glove_bundle import cluster_artifact_path, cluster_selections

    x, recording, valid, balanced, part, mask = toy
    pools = FramePools.build(recording, valid, balanced, part, 2)
    ds = SimpleNamespace(x=x, recording=recording, mask=mask, fingerprint="toy", normalization="stag")
    fresh = cluster_selections(ds, pools, [2], "test", "by_recording", 0, tmp_path)[2][0]
    npz = cluster_artifact_path(tmp_path, ds, "by_recording", "test", 2, 0, len(pools.anchors))
    good = npz.read_bytes()
    if damage == "other frames":  # a readable file, but not this partition's selection
        other = FramePools.build(recording, valid, balanced, part, 0)
        ClusterSelection.fit(x, recording, other, [2], seed=0, mask=mask)[2].save(npz.parent, npz.stem)
    else:
        npz.write_bytes({"truncated": good[: len(good) // 2], "empty": b"", "text": b"hello"}[damage])
    capsys.readouterr()
    again = cluster_selections(ds, pools, [2], "test", "by_recording", 0, tmp_path)[2][0]
    np.testing.assert_array_equal(again.chosen, fresh.chosen)
    assert f"warning: the K-means cache {npz} is " in capsys.readouterr().err
    rebuilt = ClusterSelection.cached(npz, 2, pools.anchors)  # written again, in place
    assert rebuilt is not None and np.array_equal(rebuilt.chosen, fresh.chosen)
    assert sorted(p.name for p in npz.parent.iterdir()) == [f"{npz.stem}.json", npz.name]
