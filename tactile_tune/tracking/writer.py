"""One thread that sends a sweep's MLflow writes in order, batching each run's epochs.

The sweep's MLflow callback (``mlflow_callback.py``) queues every write but run creation here,
so the Tune loop never waits on the store.  A round trip to a tracking server costs tens of
milliseconds whatever a batch holds, so a writer that fell behind catches up by merging each
run's queued epoch batches into one ``log_batch`` call.  Each run's writes keep their order:
any other write to a run (its completion, an error) first sends the epochs queued for it; a
write that names no run sends everything queued before it.  A failed write is retried (a
tracking server restart of about 15 s is ridden out), then handed to ``failed`` and the rest
go on: a resume records what was missed.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable

from tactile_tune.files import is_disk_full

# MLflow's limits for one log_batch call (1,000 metrics, 100 tags); the most writes taken
# off the queue per round.
MLFLOW_MAX_METRICS, MLFLOW_MAX_TAGS, MAX_DRAIN = 1000, 100, 2000
RETRY_DELAYS_S = (0.5, 1.0, 2.0, 4.0, 8.0)


def with_retries(fn, args, delays=RETRY_DELAYS_S) -> None:
    """``fn(*args)``, tried again after each of ``delays``; a full disk is not waited on."""
    for delay in delays:
        try:
            return fn(*args)
        except Exception as e:
            if is_disk_full(e):  # waiting frees no space: the driver stops the sweep instead
                raise
            time.sleep(delay)
    fn(*args)


class BatchingWriter:
    """``submit(fn, *args)`` queues a write; ``flush()`` waits until every queued one is done.

    ``client`` is the store's ``MlflowClient``: its ``log_batch`` calls with metrics or tags and
    no params are the ones merged.  ``failed(fn, error)`` hears of a write that failed after its
    retries.  ``down`` (set by the owner when the store is away) makes each write one try."""

    def __init__(self, client, failed: Callable[[Callable, Exception], None]):
        self.client, self.failed = client, failed
        self.down = False
        self._queue: queue.Queue = queue.Queue()
        self._thread: threading.Thread | None = None

    def submit(self, fn, *args) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._drain, name="mlflow-writer", daemon=True)
            self._thread.start()
        self._queue.put((fn, args))

    def backlog(self) -> int:
        """Writes queued and not yet taken by the thread."""
        return self._queue.qsize()

    def flush(self) -> None:
        if self._thread is not None:
            self._queue.put((None, ()))
            self._thread.join()
            self._thread = None

    def _drain(self) -> None:
        while True:
            items = [self._queue.get()]
            # Whatever else is queued now, to coalesce; the stop mark is always the last.
            while items[-1][0] is not None and len(items) < MAX_DRAIN:
                try:
                    items.append(self._queue.get_nowait())
                except queue.Empty:
                    break
            try:
                for fn, args in self.coalesce(items):
                    if fn is None:
                        return
                    try:
                        with_retries(fn, args, () if self.down else RETRY_DELAYS_S)
                        self.down = False
                    except Exception as e:  # keep going; resume records what was missed
                        self.failed(fn, e)
            finally:
                for _ in items:
                    self._queue.task_done()

    def coalesce(self, items: list) -> list:
        """The queued writes with each run's epoch batches merged into one call per run."""
        out, pending = [], {}  # run id -> [metrics, tags by key]

        def send(run_id):
            metrics, tags = pending.pop(run_id)
            out.append((self.client.log_batch, (run_id, metrics, [], list(tags.values()))))

        for fn, args in items:
            run_id = args[0] if args and isinstance(args[0], str) else None
            if fn == self.client.log_batch and not args[2]:  # metrics and tags, no params
                _, metrics, _, tags = args
                held = pending.get(run_id)
                if held is not None and (
                    len(held[0]) + len(metrics) > MLFLOW_MAX_METRICS or len(held[1]) + len(tags) > MLFLOW_MAX_TAGS
                ):
                    send(run_id)
                held = pending.setdefault(run_id, [[], {}])
                held[0].extend(metrics)
                held[1].update({t.key: t for t in tags})  # the latest value of a tag wins
                continue
            for queued in [run_id] if run_id is not None else list(pending):
                if queued in pending:
                    send(queued)
            out.append((fn, args))
        for run_id in list(pending):
            send(run_id)
        return out
