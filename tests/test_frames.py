import json

import numpy as np
import pytest
from sklearn.cluster import KMeans
from sklearn.decomposition import PCA

from tactile_tune.frames import KMEANS_INITS, ClusterSelection, FramePools, random_selection
from tests.frame_toys import toy_frames


@pytest.fixture
def toy():
    """The toy set of tests/frame_toys.py: 4 recordings x 30 frames, two grasp styles each."""
    return toy_frames()


def test_random_selection_stays_in_the_anchors_recording_and_partition(toy):
    x, recording, valid, balanced, part, _ = toy
    pools = FramePools.build(recording, valid, balanced, part, 0)
    idx = random_selection(pools, 5, np.random.default_rng(1))
    assert idx.shape == (len(pools.anchors), 5)
    assert (idx[:, 0] == pools.anchors).all()
    assert (recording[idx] == recording[idx[:, :1]]).all()
    assert valid[idx].all() and (part[idx] == 0).all()
    again = random_selection(pools, 5, np.random.default_rng(2))
    assert not np.array_equal(idx, again)  # redrawn with a new generator (each epoch)


def test_cluster_selection_takes_distinct_clusters(toy):
    x, recording, valid, balanced, part, mask = toy
    pools = FramePools.build(recording, valid, balanced, part, 0)
    fits = ClusterSelection.fit(x, recording, pools, [1, 2, 3], seed=0, mask=mask)
    assert set(fits) == {1, 2, 3}
    assert (fits[1].chosen[:, 0] == pools.anchors).all() and fits[1].chosen.shape[1] == 1
    for n in (2, 3):
        sel = fits[n]
        assert (recording[sel.chosen] == recording[sel.chosen[:, :1]]).all()
        for rec, m in sel.models.items():
            label = dict(zip(m["frames"].tolist(), m["labels"].tolist()))
            rows = sel.chosen[recording[sel.chosen[:, 0]] == rec]
            for row in rows:
                clusters = [label[f] for f in row]
                assert len(set(clusters)) == n  # the anchor's cluster plus N-1 others
            assert m["centroids"].shape == (n, m["pca_components"].shape[0])
            assert m["cluster_sizes"].sum() == len(m["frames"])


def test_cluster_artifacts_round_trip(toy, tmp_path):
    x, recording, valid, balanced, part, mask = toy
    pools = FramePools.build(recording, valid, balanced, part, 2)
    sel = ClusterSelection.fit(x, recording, pools, [2], seed=0, mask=mask)[2]
    npz, js = sel.save(tmp_path, "test_N2")
    back = ClusterSelection.load(npz)
    np.testing.assert_array_equal(back.chosen, sel.chosen)
    assert set(back.models) == set(sel.models)
    summary = json.loads(js.read_text())
    assert summary["n_frames"] == 2 and set(summary["recordings"]) == {str(r) for r in sel.models}
    for rec, m in sel.models.items():
        assert set(back.models[rec]) == set(m)
        for name, value in m.items():
            np.testing.assert_array_equal(back.models[rec][name], value, err_msg=f"rec{rec}_{name}")
    # The readable summary is the artifact MLflow records: its numbers must be the fit's.
    assert set(summary) == {"n_frames", "pca_components", "recordings"} and summary["pca_components"] == 8
    for rec, m in sel.models.items():
        row = summary["recordings"][str(rec)]
        assert set(row) == {"frames", "cluster_sizes", "inertia", "explained_variance"}
        assert row["frames"] == len(m["frames"]) == sum(row["cluster_sizes"])
        assert row["cluster_sizes"] == np.bincount(m["labels"], minlength=2).tolist() and len(row["cluster_sizes"]) == 2
        assert row["inertia"] == pytest.approx(float(m["inertia"])) and row["inertia"] >= 0
        assert row["explained_variance"] == pytest.approx(float(m["explained_variance_ratio"].sum()), rel=1e-6)
        assert 0 < row["explained_variance"] <= 1 + 1e-6


def test_subsample_keeps_per_class_counts(toy):
    x, recording, valid, balanced, part, _ = toy
    y = recording % 2
    pools = FramePools.build(recording, valid, balanced, part, 0).subsample(3, y, seed=0)
    assert np.bincount(y[pools.anchors]).tolist() == [3, 3]


def test_random_selection_draws_distinct_others_never_the_anchor(toy):
    x, recording, valid, balanced, part, _ = toy
    pools = FramePools.build(recording, valid, balanced, part, 0)
    for seed in range(5):
        idx = random_selection(pools, 8, np.random.default_rng(seed))
        for row in idx:
            assert len(set(row.tolist())) == 8  # anchor plus 7 distinct others


def test_random_selection_repeats_only_when_the_recording_is_short():
    recording = np.array([0, 0, 0, 1])  # recording 0 has 3 frames, recording 1 one
    ones = np.ones(4, bool)
    pools = FramePools.build(recording, ones, ones, np.zeros(4, np.int8), 0)
    idx = random_selection(pools, 5, np.random.default_rng(0))
    for row in idx[:3]:  # 2 other frames for 4 slots: drawn with replacement, never the anchor
        assert row[0] not in row[1:] and set(row[1:].tolist()) <= set(range(3))
    assert idx[3].tolist() == [3] * 5  # a one-frame recording has only its anchor


def test_random_selection_is_uniform_over_the_others(toy):
    x, recording, valid, balanced, part, _ = toy
    pools = FramePools.build(recording, valid, balanced, part, 0)
    first = np.flatnonzero(recording[pools.anchors] == 0)[0]
    rng = np.random.default_rng(3)
    picks = np.concatenate([random_selection(pools, 4, rng, anchors=np.array([first]))[0, 1:] for _ in range(3000)])
    counts = np.bincount(picks, minlength=30)[np.flatnonzero(valid[:30])]
    counts = counts[np.flatnonzero(valid[:30]) != pools.anchors[first]]
    assert counts.min() > 0.8 * counts.mean() and counts.max() < 1.2 * counts.mean()


def test_cluster_step_is_stags_recipe(toy):
    """PCA(8), one global min-max scale, KMeans(k-means++, n_init 50): the same labels as sklearn run so."""
    x, recording, valid, balanced, part, mask = toy
    x = x.copy()
    x[np.arange(120) % 5 == 0, 8:12] += 0.3  # a weaker mode: components of very different variance
    pools = FramePools.build(recording, valid, balanced, part, 0)
    sel = ClusterSelection.fit(x, recording, pools, [3], seed=0, mask=mask)[3]
    assert KMEANS_INITS == 50
    for m in sel.models.values():
        feats = x[m["frames"]].reshape(len(m["frames"]), -1)
        emb = PCA(n_components=8, random_state=0).fit_transform(feats)
        z = (emb - emb.min()) / (emb.max() - emb.min())
        ref = KMeans(n_clusters=3, init="k-means++", n_init=50, random_state=0).fit(z).labels_
        np.testing.assert_array_equal(m["labels"], ref)
        assert np.isclose(m["scale_min"], emb.min(), atol=1e-4)


def test_cluster_picks_come_in_shuffled_order(toy):
    x, recording, valid, balanced, part, mask = toy
    pools = FramePools.build(recording, valid, balanced, part, 0)
    sel = ClusterSelection.fit(x, recording, pools, [3], seed=0, mask=mask)[3]
    orders = set()
    for rec, m in sel.models.items():
        label = dict(zip(m["frames"].tolist(), m["labels"].tolist()))
        for row in sel.chosen[recording[sel.chosen[:, 0]] == rec]:
            orders.add(label[int(row[1])] < label[int(row[2])])
    assert orders == {True, False}  # both orders of the two other clusters occur
