import os
import signal

import pytest

from tactile_tune.orchestrator.interrupt import sigint_watch


def _ray_like_handler():
    """What Ray Tune's tune.run does: replace the handler, give the old one back on SIGINT."""
    original = signal.getsignal(signal.SIGINT)

    def handler(sig, frame):
        signal.signal(signal.SIGINT, original)

    signal.signal(signal.SIGINT, handler)


def test_a_ctrl_c_that_ray_caught_is_seen():
    before = signal.getsignal(signal.SIGINT)
    with sigint_watch() as w:
        _ray_like_handler()
        os.kill(os.getpid(), signal.SIGINT)
    assert w.interrupted
    assert signal.getsignal(signal.SIGINT) is before


def test_a_run_without_ctrl_c_is_not_interrupted():
    before = signal.getsignal(signal.SIGINT)
    with sigint_watch() as w:
        _ray_like_handler()
    assert not w.interrupted
    assert signal.getsignal(signal.SIGINT) is before


def test_a_second_ctrl_c_raises_as_usual():
    with pytest.raises(KeyboardInterrupt):
        with sigint_watch():
            _ray_like_handler()
            os.kill(os.getpid(), signal.SIGINT)  # Ray's: gives the marker back
            os.kill(os.getpid(), signal.SIGINT)  # the marker: KeyboardInterrupt


def test_without_ray_s_handler_nothing_is_claimed(monkeypatch):
    monkeypatch.setenv("TUNE_DISABLE_SIGINT_HANDLER", "1")
    with sigint_watch() as w:
        pass
    assert not w.interrupted
