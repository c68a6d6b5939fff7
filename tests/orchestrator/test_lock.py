"""The sweep lock: a second live run is refused, a killed run's lock is stale, other sweeps are not blocked."""

import os
import signal
import subprocess
import sys

import pytest

from tactile_tune.errors import InputError
from tactile_tune.orchestrator.lock import lock_path, sweep_lock

HOLD = """
import sys, time
from tactile_tune.orchestrator.lock import sweep_lock
with sweep_lock(sys.argv[1], "x"):
    print("held", flush=True)
    time.sleep(60)
"""


def _holder(folder: str) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", HOLD, folder], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_a_second_live_run_is_refused_and_a_killed_runs_lock_is_stale(tmp_path):
    folder = str(tmp_path / "ray_results" / "x")
    proc = _holder(folder)
    try:
        with pytest.raises(InputError, match=rf"a run of sweep 'x' is already running \(pid {proc.pid}, since "):
            with sweep_lock(folder, "x"):
                pass
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert lock_path(folder).exists()  # the killed run's file is still there, and not held
    with sweep_lock(folder, "x"):
        assert f'"pid": {os.getpid()}' in lock_path(folder).read_text()
    assert not lock_path(folder).exists()  # a run that ends leaves no lock file
    assert not (tmp_path / "ray_results").exists()  # and nothing in the user's folders


def test_locks_of_other_sweeps_do_not_block(tmp_path):
    with sweep_lock(str(tmp_path / "a"), "a"), sweep_lock(str(tmp_path / "b"), "b"):
        with pytest.raises(InputError, match="already running"):
            with sweep_lock(str(tmp_path / "a"), "a"):
                pass
