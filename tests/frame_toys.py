"""A toy glove set for the frame-selection and K-means cache tests, built in one place for both."""

from __future__ import annotations

import numpy as np


def toy_frames() -> tuple[np.ndarray, ...]:
    """4 recordings x 30 frames, two well-separated 'grasp styles' per recording."""
    rng = np.random.default_rng(0)
    recording = np.repeat(np.arange(4), 30)
    x = rng.normal(0, 0.01, (120, 32, 32)).astype(np.float32)
    x[np.arange(120) % 3 == 0, :8] += 1.0  # a second mode inside every recording
    valid = np.ones(120, bool)
    valid[::10] = False
    balanced = valid & (np.arange(120) % 2 == 0)
    part = np.where(recording < 3, 0, 2).astype(np.int8)
    mask = np.ones((32, 32), bool)
    return x, recording, valid, balanced, part, mask
