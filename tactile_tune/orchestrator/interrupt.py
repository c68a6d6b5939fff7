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
    # The marker itself fired: a Ctrl-C before Ray Tune's handler was in place, or a second one
    # after it gave the marker back.  The marker's KeyboardInterrupt can be lost: raised while
    # the main thread runs a weakref callback or a ``__del__`` (as the garbage collector calls
    # them while Ray Tune starts), Python prints "Exception ignored in" and carries on.
    requested: bool = False
    resent: bool = False


@contextlib.contextmanager
def sigint_watch(watch: Watch | None = None):
    """``with sigint_watch() as w: tuner.fit()``, then ``w.interrupted``.

    Off the main thread (a driver on the head node through ``ray://``) or with Ray's
    handler disabled (``TUNE_DISABLE_SIGINT_HANDLER``) nothing is installed and
    ``interrupted`` stays False: a SIGINT there raises KeyboardInterrupt as usual.
    Pass a ``Watch`` that a Ray Tune callback calls :func:`resend_if_lost` with, so that a
    Ctrl-C whose KeyboardInterrupt was lost still stops the sweep.
    """
    watch = watch or Watch()
    if not _main_thread() or int(os.getenv("TUNE_DISABLE_SIGINT_HANDLER", "0")):
        yield watch
        return
    previous = signal.getsignal(signal.SIGINT)

    def marker(sig, frame):  # before Ray's handler, or a second Ctrl-C after Ray gave it back
        watch.requested = True
        signal.signal(signal.SIGINT, previous)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, marker)
    try:
        yield watch
    finally:
        watch.interrupted = signal.getsignal(signal.SIGINT) is marker or watch.requested
        signal.signal(signal.SIGINT, previous)


def resend_if_lost(watch: Watch) -> None:
    """At each step of Ray Tune's loop (its handler is in place by then): if the marker fired
    and the run is still going, its KeyboardInterrupt was lost, so send the Ctrl-C again, once.
    Ray Tune's handler then stops the run as for any Ctrl-C, and ``interrupted`` is True."""
    if watch.requested and not watch.resent:
        watch.resent = True
        signal.raise_signal(signal.SIGINT)


def lost_ctrl_c_callback(watch: Watch):
    """A Ray Tune callback that calls :func:`resend_if_lost` at the start of every step (built
    here, so that importing this module does not import Ray Tune)."""
    from ray.tune import Callback

    class ResendLostCtrlC(Callback):
        def on_step_begin(self, iteration, trials, **info):
            resend_if_lost(watch)

    return ResendLostCtrlC()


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
