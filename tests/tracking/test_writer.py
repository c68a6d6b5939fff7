"""The sweep's MLflow writer thread: order, batching and failures, against a client that
records its calls (the writer is under test, not MLflow)."""

from __future__ import annotations

import threading

from mlflow.entities import Metric, RunTag

from tactile_tune.tracking import writer as w
from tactile_tune.tracking.writer import BatchingWriter


class Client:
    def __init__(self):
        self.calls = []

    def log_batch(self, run_id, metrics=(), params=(), tags=()):
        self.calls.append(("log_batch", run_id, [m.step for m in metrics], [t.value for t in tags]))

    def set_terminated(self, run_id, status="FINISHED"):
        self.calls.append(("set_terminated", run_id, status))


def _epoch(step, node="n"):
    return [Metric("loss", 1.0 / step, 0, step)], [], [RunTag("node", f"{node}{step}")]


def test_each_run_s_epochs_go_in_one_call_before_that_run_s_next_write():
    client = Client()
    wr = BatchingWriter(client, failed=lambda fn, e: None)
    gate = threading.Event()
    wr.submit(gate.wait)  # busy: what follows queues up and is drained in one round
    for step in (1, 2, 3):
        for run in ("a", "b"):
            wr.submit(client.log_batch, run, *_epoch(step))
    wr.submit(client.set_terminated, "a")
    wr.submit(client.log_batch, "b", *_epoch(4))
    wr.submit(client.log_batch, "a", [], [RunTag("p", "x")], [])  # params: never merged
    gate.set()
    wr.flush()
    assert client.calls == [
        ("log_batch", "a", [1, 2, 3], ["n3"]),  # a's epochs, before a is terminated; the latest tag
        ("set_terminated", "a", "FINISHED"),
        ("log_batch", "a", [], []),
        ("log_batch", "b", [1, 2, 3, 4], ["n4"]),  # b's, never held back by a's writes
    ]


def test_a_write_that_names_no_run_sends_everything_before_it():
    client, seen = Client(), []
    wr = BatchingWriter(client, failed=lambda fn, e: None)
    gate = threading.Event()
    wr.submit(gate.wait)
    wr.submit(client.log_batch, "a", *_epoch(1))
    wr.submit(lambda: seen.append(list(client.calls)))
    gate.set()
    wr.flush()
    assert seen == [[("log_batch", "a", [1], ["n1"])]]


def test_a_batch_stays_within_mlflow_s_limits(monkeypatch):
    monkeypatch.setattr(w, "MLFLOW_MAX_METRICS", 2)
    client = Client()
    wr = BatchingWriter(client, failed=lambda fn, e: None)
    items = [(client.log_batch, ("a", *_epoch(s))) for s in (1, 2, 3)]
    for fn, args in wr.coalesce(items):
        fn(*args)
    assert [c[2] for c in client.calls] == [[1, 2], [3]]


def test_a_failed_write_is_reported_and_the_rest_still_go():
    client, failed = Client(), []
    wr = BatchingWriter(client, failed=lambda fn, e: failed.append(str(e)))
    wr.down = True  # the store is away: one try each, no waiting

    def broken():
        raise OSError("store away")

    wr.submit(broken)
    wr.submit(client.set_terminated, "a")
    wr.flush()
    assert failed == ["store away"] and client.calls == [("set_terminated", "a", "FINISHED")]
    assert wr.down is False  # a write went through: the store is back
    wr.flush()  # nothing queued, no thread: returns at once
