import os
import signal

import pytest

from tactile_tune.orchestrator.interrupt import Watch, resend_if_lost, sigint_watch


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


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # the lost one
def test_a_ctrl_c_whose_keyboard_interrupt_was_lost_is_sent_again_to_ray_tunes_handler():
    """A Ctrl-C before Ray Tune's handler is in place: the marker raises KeyboardInterrupt, but
    inside a weakref callback (as the garbage collector runs them while Ray Tune starts) Python
    only prints "Exception ignored in" and carries on. The first step of Ray Tune's loop then
    sends the Ctrl-C again, once, and Ray's handler takes it."""
    import weakref

    class Obj:
        pass

    before = signal.getsignal(signal.SIGINT)
    with sigint_watch(Watch()) as w:
        obj = Obj()
        ref = weakref.ref(obj, lambda _: os.kill(os.getpid(), signal.SIGINT))
        del obj  # the callback runs, the marker fires inside it, and its exception is lost
        assert ref() is None and w.requested
        got = []
        original = signal.getsignal(signal.SIGINT)

        def ray_tunes(sig, frame):
            got.append(sig)
            signal.signal(signal.SIGINT, original)

        signal.signal(signal.SIGINT, ray_tunes)  # tune.run starts: its handler is in place
        resend_if_lost(w)
        resend_if_lost(w)  # a later step: nothing more is sent
    assert got == [signal.SIGINT]
    assert w.interrupted
    assert signal.getsignal(signal.SIGINT) is before


def test_without_ray_s_handler_nothing_is_claimed(monkeypatch):
    monkeypatch.setenv("TUNE_DISABLE_SIGINT_HANDLER", "1")
    with sigint_watch() as w:
        pass
    assert not w.interrupted


@pytest.fixture
def sigterm_taken(monkeypatch):
    """SIGTERM taken as Ctrl-C, as the run command does; this process's handlers put back after."""
    from tactile_tune.orchestrator import interrupt

    saved = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    # SIGINT as a new process has it: in a whole test session an earlier in-process sweep may
    # have left another handler (Ray Tune's), which a SIGTERM outside the trials would call.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    monkeypatch.setattr(interrupt, "received", [])
    monkeypatch.setattr(interrupt, "_taken", False)
    interrupt.sigterm_as_ctrl_c()
    yield interrupt
    signal.signal(signal.SIGTERM, saved[0])
    signal.signal(signal.SIGINT, saved[1])


def test_a_sigterm_during_the_trials_is_ray_tunes_stop(sigterm_taken):
    with sigint_watch() as w:
        _ray_like_handler()
        os.kill(os.getpid(), signal.SIGTERM)
    assert w.interrupted and sigterm_taken.exit_code() == 143


def test_a_sigterm_outside_the_trials_is_a_keyboard_interrupt(sigterm_taken):
    assert sigterm_taken.exit_code() == 130  # nothing received yet: a Ctrl-C's code
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGTERM)
    assert sigterm_taken.exit_code() == 143


def test_sigterm_is_taken_back_from_ray_init():
    """ray.init installs a SIGTERM handler that exits at once (for a local instance, after
    killing its processes); connect() puts ours back. A real process with its own local Ray."""
    import subprocess
    import sys
    import textwrap

    script = textwrap.dedent(
        """
        import sys, time
        from tactile_tune.orchestrator.interrupt import exit_code, sigterm_as_ctrl_c
        from tactile_tune.orchestrator.ray_session import connect
        sigterm_as_ctrl_c()
        connect(None, num_cpus=1)
        print("ready", flush=True)
        try:
            time.sleep(120)
        except KeyboardInterrupt:
            print("stopped as by Ctrl-C", flush=True)
            sys.exit(exit_code())
        """
    )
    env = {**os.environ, "RAY_ADDRESS": "", "RAY_USAGE_STATS_ENABLED": "0", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
    proc = subprocess.Popen(
        [sys.executable, "-c", script], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    try:
        lines = []
        for line in proc.stdout:
            lines.append(line)
            if line.strip() == "ready":
                break
        assert lines and lines[-1].strip() == "ready", "".join(lines)
        proc.send_signal(signal.SIGTERM)
        out = proc.communicate(timeout=120)[0]
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, "".join(lines) + out
    assert "stopped as by Ctrl-C" in out
