"""A full disk during a sweep: stop at the first sign, in one line, resumable.

When the disk under the Ray Tune storage or the MLflow store fills, every writer fails
on its own: each trial's checkpoint upload (Ray logs a traceback, then retries the
trial), Ray's experiment-state sync (a traceback every few seconds), and each MLflow
write (sqlite's "database or disk is full", logged with a traceback by MLflow, then
retried by our writer).  Left alone, that was dozens of tracebacks and a sweep that
never ended.

So while a sweep's ``Tuner.fit`` runs, :func:`watch` filters the three loggers those
tracebacks come from, and our MLflow writer reports its failures here.  The first
disk-full error stops the experiment the way Ctrl-C does (Ray Tune's own stop
handler, on SIGUSR1: it stops the trials and saves its state), and the driver then ends with one
line and the resume command.  Other records pass through untouched.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading

from tactile_tune.files import DISK_FULL_SIGNS, is_disk_full

# Where a full disk is logged, with tracebacks: a trial's failed task, Ray's state sync and
# its experiment state, MLflow's sqlite session; then Ray's stop notice and its reading back
# of results that were never written.
LOGGERS = (
    "ray.tune.execution.tune_controller",
    "ray.train._internal.syncer",
    "ray.tune.execution.experiment_state",
    "mlflow.store.db.utils",
    "ray.tune.tune",
    "ray.tune.analysis.experiment_analysis",
)


class Watch(logging.Filter):
    """The disk-full state of one ``Tuner.fit``: ``full`` holds the first error's line."""

    def __init__(self):
        super().__init__()
        self.full: str | None = None
        self.running = False  # inside fit, where Ray Tune's SIGINT handler is installed
        self._lock = threading.Lock()

    def report(self, error: BaseException | str) -> bool:
        """Note ``error`` if it is a full disk, and stop the experiment at the first one."""
        if not is_disk_full(error):
            return False
        with self._lock:
            first, self.full = self.full is None, self.full or _line(error)
        if first:  # the trials' futures then end in errors nobody reads: Ray would log each
            os.environ["RAY_IGNORE_UNHANDLED_ERRORS"] = "1"
        if first and self.running and _tune_stops_on_sigusr1():
            os.kill(os.getpid(), signal.SIGUSR1)  # Ray Tune's handler: stop, save the state
        return True

    def filter(self, record: logging.LogRecord) -> bool:
        error = record.exc_info[1] if record.exc_info else None
        if error is not None and self.report(error) or self.report(record.getMessage()):
            return False
        # Once the disk is full the rest is its aftermath: Ray's "Stop signal received",
        # trials whose results were never written.  The driver says it in one line.
        return not self.full


def _tune_stops_on_sigusr1() -> bool:
    """Whether Ray Tune's stop handler is installed: by ``fit`` on the main thread, Ray
    Tune stops an experiment on SIGUSR1 as on Ctrl-C, saving its state to resume from."""
    handler = signal.getsignal(signal.SIGUSR1)
    return callable(handler) and getattr(handler, "__module__", "").startswith("ray.tune")


@contextlib.contextmanager
def watch():
    """``with watch() as w: tuner.fit()``; afterwards ``w.full`` says whether the disk filled."""
    w = Watch()
    loggers = [logging.getLogger(n) for n in LOGGERS]
    for lg in loggers:
        lg.addFilter(w)
    w.running = True
    try:
        yield w
    finally:
        w.running = False
        for lg in loggers:
            lg.removeFilter(w)


def _line(error: BaseException | str) -> str:
    """The line that says the disk is full (a Ray task error puts it under a traceback)."""
    lines = [ln.strip() for ln in str(error).splitlines() if ln.strip()]
    said = [ln for ln in lines if any(s in ln.lower() for s in DISK_FULL_SIGNS)]
    return (said or lines or [type(error).__name__])[-1][:200]
