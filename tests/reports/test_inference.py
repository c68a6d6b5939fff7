"""Inference time per sample (the glove report's table): real models on this CPU."""

import math

from tactile_tune.reports.inference import device_name, time_per_sample


def test_a_cpu_is_named_with_its_torch_threads():
    name = device_name("cpu")
    assert name.startswith("CPU ") and name.endswith(" torch threads")


def test_time_per_sample_at_each_batch_size():
    out = time_per_sample("resnet10_v1", 1, batches=(1, 4), min_seconds=0.0, min_reps=2, max_reps=2)
    assert set(out) == {"device", "batch1", "batch4"}
    assert out["device"].startswith("CPU ")
    assert all(math.isfinite(out[k]) and 0 < out[k] < 5 for k in ("batch1", "batch4"))
