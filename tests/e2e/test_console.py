"""What a person sees: the live progress bar under a real pseudo-terminal, plain lines in a pipe.

Both run the real command in its own process (its own local Ray), on the smoke profile.
No timing is asserted.
"""

import os
import pty
import re
import subprocess
import sys

ARGS = ["-m", "tactile_tune.cli", "run", "glove_grid", "--profile", "smoke", "--study", "lr"]
ENV = {
    **os.environ,
    "MLFLOW_DISABLE_TELEMETRY": "true",
    "RAY_USAGE_STATS_ENABLED": "0",
    "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
    "COLUMNS": "100",
    "TERM": "xterm-256color",
}
PLAIN = re.compile(r"^\[\s*\d+s\] \d+/\d+ done, \d+ running, \d+ pending, \d+ failed \| done: \S+.* \| ETA \S+$")


def _workdir(tmp_path, data_cache):
    (tmp_path / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    return tmp_path


def test_a_terminal_gets_one_live_bar_that_ends_before_the_summary(tmp_path, data_cache):
    cwd = _workdir(tmp_path, data_cache)
    pid, fd = pty.fork()
    if pid == 0:  # the child: the command, its stdout a terminal
        os.chdir(cwd)
        os.execve(sys.executable, [sys.executable, *ARGS, "--name", "tty"], ENV)
    chunks = []
    while True:
        try:
            data = os.read(fd, 65536)
        except OSError:  # EIO: the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    _, status = os.waitpid(pid, 0)
    text = b"".join(chunks).decode(errors="replace")
    assert os.waitstatus_to_exitcode(status) == 0, text[-2000:]
    assert "\x1b[?25l" in text, "the live display never started (the cursor was never hidden)"
    assert "ETA" in text and "━" in text  # rich's bar with our status text
    end = text.rindex("\x1b[?25h")  # the cursor shown again: the live display stopped
    assert end < text.index("trials finished, 0 failed")  # and before the summary
    assert not any(PLAIN.match(line.strip()) for line in text.splitlines())  # no plain lines


def test_a_pipe_gets_one_plain_line_per_trial_with_an_eta(tmp_path, data_cache):
    cwd = _workdir(tmp_path, data_cache)
    proc = subprocess.run(
        [sys.executable, *ARGS, "--name", "pipe"], cwd=cwd, env=ENV, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "\x1b[" not in proc.stdout  # no terminal control codes in a log
    lines = [ln for ln in proc.stdout.splitlines() if PLAIN.match(ln)]
    total = int(re.search(r"(\d+) of (\d+) trials finished", proc.stdout).group(2))
    assert len(lines) == total
    assert lines[-1].startswith("[") and f"{total}/{total} done" in lines[-1]


def test_quiet_prints_only_the_summary(tmp_path, data_cache):
    cwd = _workdir(tmp_path, data_cache)
    proc = subprocess.run(
        [sys.executable, *ARGS, "--name", "quiet", "--quiet"],
        cwd=cwd,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert not any(PLAIN.match(ln) for ln in proc.stdout.splitlines())
    assert "Glove paper grid" not in proc.stdout  # no header
    first = next(ln for ln in proc.stdout.splitlines() if ln.strip())
    # the summary comes first: its table's title, or the count where a smoke sweep has no table
    assert re.search(r"sweep quiet|^2 of 2 trials finished, 0 failed\.$", first), first
    assert proc.stderr == ""
