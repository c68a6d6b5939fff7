"""A glove bundle made by hand, small enough to know every answer."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tactile_tune.data.stag import TEST, TRAIN, VAL
from tactile_tune.frames import FramePools
from tactile_tune.glove_bundle import GloveBundle

N_CLASSES, PER_RECORDING = 4, 4


@pytest.fixture
def tiny_bundle():
    """``tiny_bundle(n_frames)``: a bundle with cluster selections for N = 1 and ``n_frames``."""
    return _bundle


def _bundle(n_frames: int = 2) -> GloveBundle:
    """Four classes, three recordings each (train, val, test) of four frames; frame f of class c
    is filled with c, so a network can read the class off any frame."""
    rng = np.random.default_rng(0)
    recording = np.repeat(np.arange(N_CLASSES * 3), PER_RECORDING)
    y = recording // 3
    part = np.array([TRAIN, VAL, TEST])[recording % 3]
    x = (y[:, None, None] + 0.01 * rng.standard_normal((len(y), 32, 32))).astype(np.float32)
    ones = np.ones(len(y), bool)
    pools = {name: FramePools.build(recording, ones, ones, part, which)
             for name, which in (("train", TRAIN), ("val", VAL), ("test", TEST))}
    clusters = {(n, name): np.repeat(pools[name].anchors[:, None], n, 1)
                for n in (1, n_frames) for name in ("val", "test")}
    # Passed only where GloveBundle still has them: issue 17 drops the unused source and split.
    fields = {"x": x, "y": y.astype(np.int64), "classes": tuple("abcd"), "pools": pools, "clusters": clusters,
              "cluster_files": {}, "source": "synthetic", "split": "by_recording"}
    return GloveBundle(**{f.name: fields[f.name] for f in dataclasses.fields(GloveBundle)})
