"""Stops by signal: whether Ray Tune was stopped by Ctrl-C during ``Tuner.fit``, and
SIGTERM taken as a Ctrl-C.

Ray Tune (2.60, ``tune.run``) installs its own SIGINT handler when a run starts,
remembers the handler it replaced, and puts that one back on the first SIGINT,
after which it checkpoints and returns normally.  ``fit`` itself does not say
that it was interrupted.  So the block installs a marker handler of its own
first: finding the marker back in place afterwards means Ray's handler fired.

SIGTERM is what a scheduler's pre-emption, ``timeout``, systemd and ``docker
stop`` send.  Ray handles it in neither way a sweep needs: ``ray.init`` installs
a handler that exits at once (``sys.exit``, or for a local instance after
killing its processes), from wherever the main thread was, so runs stayed
RUNNING and no resume command was printed.  :func:`sigterm_as_ctrl_c` takes it
back for the ``run`` command, and :func:`retake_sigterm` after every
``ray.init``: a SIGTERM then does what the SIGINT handler in place at that
moment does (Ray Tune's stop during the trials, a KeyboardInterrupt outside
them), and the command exits with 143 instead of 130.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from dataclasses import dataclass


@dataclass
class Watch:
    interrupted: bool = False


@contextlib.contextmanager
def sigint_watch():
    """``with sigint_watch() as w: tuner.fit()``, then ``w.interrupted``.

    Off the main thread (a driver on the head node through ``ray://``) or with Ray's
    handler disabled (``TUNE_DISABLE_SIGINT_HANDLER``) nothing is installed and
    ``interrupted`` stays False: a SIGINT there raises KeyboardInterrupt as usual.
    """
    watch = Watch()
    if not _main_thread() or int(os.getenv("TUNE_DISABLE_SIGINT_HANDLER", "0")):
        yield watch
        return
    previous = signal.getsignal(signal.SIGINT)

    def marker(sig, frame):  # a second Ctrl-C, after Ray gave the handler back
        signal.signal(signal.SIGINT, previous)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, marker)
    try:
        yield watch
    finally:
        watch.interrupted = signal.getsignal(signal.SIGINT) is marker
        signal.signal(signal.SIGINT, previous)


# The stop signals this process received, oldest first (the CLI's exit code reads them).
received: list[int] = []
_taken = False  # whether SIGTERM is taken as Ctrl-C in this process (sigterm_as_ctrl_c)


def _on_sigterm(sig, frame) -> None:
    received.append(signal.SIGTERM)
    handler = signal.getsignal(signal.SIGINT)
    if callable(handler):  # Ray Tune's, our marker, or Python's own (a KeyboardInterrupt)
        handler(signal.SIGINT, frame)
    else:  # SIGINT ignored or left to the system: stop all the same
        raise KeyboardInterrupt


def sigterm_as_ctrl_c() -> None:
    """From now on, SIGTERM stops this process the way Ctrl-C does (on the main thread only:
    elsewhere Python cannot install a handler, and SIGTERM keeps its default)."""
    global _taken
    if _main_thread():
        _taken = True
        signal.signal(signal.SIGTERM, _on_sigterm)


def retake_sigterm() -> None:
    """After ``ray.init``, which installs its own SIGTERM handler: ours again, if it was."""
    if _taken and _main_thread() and signal.getsignal(signal.SIGTERM) is not _on_sigterm:
        signal.signal(signal.SIGTERM, _on_sigterm)


def exit_code() -> int:
    """What a stopped command exits with: 128 + the signal, as a shell reports it (130 for
    Ctrl-C, 143 for SIGTERM)."""
    return 128 + (signal.SIGTERM if signal.SIGTERM in received else signal.SIGINT)


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()
