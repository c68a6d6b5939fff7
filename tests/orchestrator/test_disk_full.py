"""Stopping Ray Tune at the first sign of a full disk (its real stop handler), and nothing else."""

import errno
import logging
import signal

from tactile_tune.orchestrator import disk_full


def test_the_first_full_disk_stops_ray_tune_and_its_tracebacks_are_dropped(monkeypatch):
    """Ray Tune's own stop handler, installed as ``fit`` installs it, receives the stop."""
    monkeypatch.delenv("RAY_IGNORE_UNHANDLED_ERRORS", raising=False)  # the watch sets it
    from ray.tune.tune import _setup_signal_catching

    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGUSR1)}
    seen = []

    class Keep(logging.Handler):
        def emit(self, record):
            seen.append(record.getMessage())

    log = logging.getLogger("ray.tune.execution.tune_controller")
    keep = Keep()
    log.addHandler(keep)
    try:
        with disk_full.watch() as w:
            stopped = _setup_signal_catching()
            log.error("Trial task failed for trial t1", exc_info=OSError(errno.ENOSPC, "No space left on device"))
            assert stopped.wait(5)  # Ray Tune was told to stop, as by Ctrl-C
            log.error("Trial task failed for trial t2 (a later one)")
        assert w.full == "[Errno 28] No space left on device"
        assert seen == []  # neither the traceback nor its aftermath reached the console
        log.error("after the sweep")  # the filter is gone with the block
        assert seen == ["after the sweep"]
    finally:
        log.removeHandler(keep)
        for s, h in saved.items():
            signal.signal(s, h)


def test_other_records_pass_and_nothing_is_signalled():
    log = logging.getLogger("ray.train._internal.syncer")
    with disk_full.watch() as w:
        record = log.makeRecord(log.name, logging.WARNING, __file__, 1, "Last sync failed: timeout", (), None)
        assert w.filter(record)
    assert w.full is None
