"""Whether Ray Tune was stopped by Ctrl-C during ``Tuner.fit``.

Ray Tune (2.60, ``tune.run``) installs its own SIGINT handler when a run starts,
remembers the handler it replaced, and puts that one back on the first SIGINT,
after which it checkpoints and returns normally.  ``fit`` itself does not say
that it was interrupted.  So the block installs a marker handler of its own
first: finding the marker back in place afterwards means Ray's handler fired.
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
    if threading.current_thread() is not threading.main_thread() or int(os.getenv("TUNE_DISABLE_SIGINT_HANDLER", "0")):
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
