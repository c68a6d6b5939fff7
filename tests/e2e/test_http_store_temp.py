"""A sweep and a report on an HTTP tracking store download the runs' artifacts to build the
report, into ``tactile-tune-report-*`` folders under the temporary directory: none may be left
behind once the command ends (issue 32, finding 15). A real ``mlflow server`` on 127.0.0.1, a
real sweep on the session's Ray, each command a real process with its own TMPDIR."""

import subprocess
import sys

from tests.e2e.helpers import free_port, mlflow_server, server_env, stop_server


def test_no_report_folders_are_left_in_the_temporary_directory(tmp_path, ray_address, data_cache):
    (tmp_path / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    port = free_port()
    uri = f"http://127.0.0.1:{port}"
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {**server_env(), "TMPDIR": str(tmp)}
    commands = {
        "run": ("run", "nshot", "--profile", "smoke", "--study", "transfer", "--methods", "NN,OL-mean"),
        "report": ("report", "nshot", "--format", "md"),
    }
    server = mlflow_server(tmp_path, port)
    try:
        for name, args in commands.items():
            extra = ("--address", ray_address) if name == "run" else ()
            p = subprocess.run(
                [sys.executable, "-m", "tactile_tune.cli", *args, *extra, "--tracking-uri", uri],
                cwd=tmp_path,
                env=env,
                capture_output=True,
                text=True,
                timeout=400,
            )
            assert p.returncode == 0, p.stdout + p.stderr
            assert "logged on parent run" in p.stdout or name == "run", p.stdout
            left = sorted(q.name for q in tmp.glob("tactile-tune-report-*"))
            assert not left, f"after {name}: {left} left in {tmp}"
    finally:
        stop_server(server)
    assert (tmp_path / "reports").is_dir()  # the report itself is where it belongs
