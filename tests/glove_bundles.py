"""A glove bundle made by hand, small enough to know every answer (the ``tiny_bundle``
fixture of tests/conftest.py)."""

from __future__ import annotations

import numpy as np

from tactile_tune.data.stag import TEST, TRAIN, VAL
from tactile_tune.frames import FramePools
from tactile_tune.glove_bundle import GloveBundle

N_CLASSES, PER_RECORDING = 4, 4


def tiny_bundle(n_frames: int = 2) -> GloveBundle:
    """Four classes, three recordings each (train, val, test) of four frames; frame f of class c
    is filled with c, so a network can read the class off any frame."""
    rng = np.random.default_rng(0)
    recording = np.repeat(np.arange(N_CLASSES * 3), PER_RECORDING)
    y = recording // 3
    part = np.array([TRAIN, VAL, TEST])[recording % 3]
    x = (y[:, None, None] + 0.01 * rng.standard_normal((len(y), 32, 32))).astype(np.float32)
    ones = np.ones(len(y), bool)
    pools = {
        name: FramePools.build(recording, ones, ones, part, which)
        for name, which in (("train", TRAIN), ("val", VAL), ("test", TEST))
    }
    clusters = {
        (n, name): np.repeat(pools[name].anchors[:, None], n, 1) for n in (1, n_frames) for name in ("val", "test")
    }
    return GloveBundle(x, y.astype(np.int64), tuple("abcd"), pools, clusters, cluster_files={})
