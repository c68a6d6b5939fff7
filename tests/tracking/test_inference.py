"""Inference time per sample (recorded at a glove sweep's end, the report's table): real models on this CPU."""

import math

from tactile_tune.tracking.inference import device_name, time_per_sample


def test_a_cpu_is_named_with_its_torch_threads():
    name = device_name("cpu")
    assert name.startswith("CPU ") and name.endswith(" torch threads")


def test_time_per_sample_at_each_batch_size():
    out = time_per_sample("resnet10_v1", 1, batches=(1, 4), min_seconds=0.0, min_reps=2, max_reps=2)
    assert set(out) == {"device", "batch1", "batch4"}
    assert out["device"].startswith("CPU ")
    assert all(math.isfinite(out[k]) and 0 < out[k] < 5 for k in ("batch1", "batch4"))


def test_a_sweep_s_times_are_recorded_once_and_a_report_only_reads_them(tmp_path, monkeypatch):
    from tactile_tune.reports import glove
    from tactile_tune.reports.record import open_sweep
    from tactile_tune.tracking import inference
    from tests.recorded_store import glove_store

    store = glove_store(tmp_path / "store", {"nf": ("nframes", ["1", "2"])}, repeats=1, epochs=1)
    timed = []

    def fake_time(arch, n):  # the record keeps what was measured; the machine's speed is not under test
        timed.append((arch, n))
        return {"device": "CPU test", "batch1": 0.001 * n, "batch16": 0.0005 * n}

    monkeypatch.setattr(inference, "time_per_sample", fake_time)
    with open_sweep(store.uri, "nf") as rec:
        assert inference.recorded_inference(rec) is None
        section = glove._inference(rec)
        assert section.tables == [] and "Not recorded" in section.text[0] and timed == []
        inference.record_inference(rec)
        shapes = sorted(timed)
        inference.record_inference(rec)  # again, as a resume's end does: nothing new to time
        assert sorted(timed) == shapes and len(shapes) == 2
    with open_sweep(store.uri, "nf") as rec:  # a later report: read, never timed
        (table,) = glove._inference(rec).tables
        assert [row[:4] for row in table.rows] == [[a, str(n), f"{n:.2f}", f"{0.5 * n:.2f}"] for a, n in shapes]
    assert len(timed) == 2
