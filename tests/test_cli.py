"""The command line: bad input is one line naming the problem, exit 2, no traceback, nothing created;
--shots is checked before any data is made; --overwrite asks first."""

import os
import subprocess
import sys
import time

import numpy as np
import pytest
import scipy.io
from click.testing import CliRunner

from tactile_tune.cli import main
from tactile_tune.errors import InputError
from tactile_tune.search_spaces.registry import all_spaces

# The imports of a run (torch, ray, mlflow, the reports) here, not in a timed test.
all_spaces()
import tactile_tune.orchestrator.sweep  # noqa: E402, F401
import tactile_tune.reports  # noqa: E402, F401

GOOD = ["run", "glove_grid", "--profile", "smoke", "--study", "lr"]


def _bad_mat(tmp_path, kind):
    if kind == "pickled":  # an object array: loading it would need pickle
        path = tmp_path / "pickled.npz"
        np.savez(path, X=np.array([{"a": 1}], dtype=object), y=np.zeros(1), classes=np.array(["a"]))
        return path
    path = tmp_path / f"{kind}.mat"
    if kind == "corrupt":
        path.write_bytes(b"MATLAB 5.0 MAT-file, this is not really one" + os.urandom(64))
    elif kind == "fields":
        scipy.io.savemat(path, {"pressure": [[1, 2]], "objects": ["a"]})
    return path


CASES = [
    (["run", "glove_grid", "--study", "colour"], "unknown study 'colour'"),
    (["run", "glove_grid", "--profile", "huge"], "unknown profile 'huge'"),
    (["run", "banana"], "unknown search space 'banana'"),
    ([*GOOD, "--set", "arch=vgg16"], "unknown model 'vgg16'"),
    ([*GOOD, "--set", "colour=red"], "unknown --set key 'colour'"),
    ([*GOOD, "--set", "epochs"], "bad --set 'epochs'"),
    (["run", "glove_grid", "--study", "nframes", "--set", "epochs=-3"], "epochs=-3 is out of range"),
    ([*GOOD, "--set", "dropout=2"], "dropout=2 is out of range"),
    ([*GOOD, "--max-concurrent", "0"], "--max-concurrent=0 is out of range"),
    ([*GOOD, "--data", "missing.mat"], "does not exist"),
    ([*GOOD, "--data", "@corrupt"], "corrupt.mat"),
    ([*GOOD, "--data", "@fields"], "fields.mat"),
    ([*GOOD, "--tracking-uri", "http://127.0.0.1:9"], "tracking server http://127.0.0.1:9 is unreachable"),
    ([*GOOD, "--resume", "--name", "never-ran"], "no sweep named 'never-ran' to resume"),
    (["frobnicate"], "No such command 'frobnicate'"),
    ([*GOOD, "--address", "127.0.0.1:1"], "cannot connect to Ray at 127.0.0.1:1"),
    ([*GOOD, "--address", "nonsense"], "bad Ray address 'nonsense'"),
    ([*GOOD, "--storage", "/proc/tactile"], "storage path /proc/tactile is not writable"),
    (["run", "nshot", "--methods", "OL-max"], "unknown method 'OL-max'"),
    (["run", "nshot", "--profile", "smoke", "--shots", "1,50"], "--shots 50 is too large"),
    (["run", "nshot", "--shots", "0"], "--shots 0 is out of range"),
    (["run", "nshot", "--data", "@pickled"], "pickle"),
    (["run", "nshot", "--splits", "0"], "--splits=0 is out of range"),
    (["run", "glove_grid", "--methods", "NK"], "--methods does not apply to glove_grid"),
    ([*GOOD, "--amp"], "precision fp16 runs on CUDA only"),
    ([*GOOD, "--precision", "fp16"], "precision fp16 runs on CUDA only"),
    ([*GOOD, "--amp", "--precision", "bf16"], "--amp is --precision fp16; it contradicts --precision bf16"),
    ([*GOOD, "--precision", "bf16", "--set", "precision=fp32"], "give the precision once"),
    ([*GOOD, "--set", "precision=fp8"], "unknown precision 'fp8'; known: auto, fp32, bf16, fp16"),
    ([*GOOD, "--set", "normalization=linear"], "unknown normalization 'linear'; known: stag, paper"),
    (["run", "nshot", "--amp", "--gpus-per-trial", "1"], "precision fp16 applies to glove_grid"),
    (["run", "nshot", "--set", "precision=fp8"], "unknown precision 'fp8' for nshot"),
    ([*GOOD, "--max-failures", "-1"], "--max-failures=-1 is out of range: must be >= 0"),
    ([*GOOD, "--cpus-per-trial", "nan"], "--cpus-per-trial must be a number > 0"),
    ([*GOOD, "--gpus-per-trial", "inf"], "--gpus-per-trial a number >= 0"),
    ([*GOOD, "--cpus-per-trial", "1000"], "--cpus-per-trial=1000 is more than this machine's"),
    (["status", "it's"], 'no sweep named "it\'s": a sweep name has no quotes'),
    (["report", "glove_grid", "--sweep", "a'b"], 'no sweep named "a\'b": a sweep name has no quotes'),
    (["compare", "a`b", "c"], "no sweep named 'a`b': a sweep name has no quotes"),
    ([*GOOD, "--address", "ray://127.0.0.1:1"], "with a ray:// address, give --storage as a URI"),
    (
        [*GOOD, "--address", "ray://127.0.0.1:1", "--storage", "file:///tmp/tactile-never"],
        "is a local file, but through a ray:// address the sweep records from the cluster's head",
    ),
]


@pytest.mark.parametrize("args, message", CASES, ids=[c[1][:40] for c in CASES])
def test_bad_input(cli, tmp_path, args, message):
    args = [str(_bad_mat(tmp_path, a[1:])) if a.startswith("@") else a for a in args]
    before = set(os.listdir(tmp_path))
    result = cli(*args)
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert message in lines[0]
    assert "Traceback" not in result.output
    assert set(os.listdir(tmp_path)) == before  # no mlflow.db, no ray_results, nothing


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="this machine has a GPU")
def test_a_gpu_trial_without_a_gpu_is_refused(cli, tmp_path):
    before = set(os.listdir(tmp_path))
    result = cli(*GOOD, "--gpus-per-trial", "0.5")
    assert result.exit_code == 2
    assert result.stderr.strip() == (
        "error: --gpus-per-trial=0.5 but this machine has no CUDA GPU; use --address to run on a cluster that has GPUs"
    )
    assert set(os.listdir(tmp_path)) == before


def test_bad_input_from_a_real_process_has_no_traceback(tmp_path):
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true", "RAY_USAGE_STATS_ENABLED": "0"}
    proc = subprocess.run(
        [sys.executable, "-m", "tactile_tune.cli", "run", "glove_grid", "--study", "colour"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "error: unknown study 'colour'; known: lr, epochs, batch_size, dropout, nframes, arch, optimized, all"
    ]
    assert os.listdir(tmp_path) == []


def test_the_console_script_keeps_exit_codes_and_runs_exit_handlers(tmp_path):
    """``entry`` ends the process with os._exit: the code and the exit handlers must survive."""
    marker = tmp_path / "handler-ran"
    code = (
        "import atexit, pathlib, sys; from tactile_tune.cli import entry; "
        f"atexit.register(pathlib.Path({str(marker)!r}).touch); "
        "sys.argv = ['tactile-tune', 'run', 'no_such_space']; entry()"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    known = ", ".join(all_spaces())
    assert out.stderr.strip().splitlines() == [f"error: unknown search space 'no_such_space'; known: {known}"]
    assert marker.exists()


@pytest.mark.parametrize("args", [["status", "x"], ["report", "glove_grid"], GOOD], ids=["status", "report", "run"])
def test_an_mlflow_db_that_is_not_sqlite_is_one_line(cli, tmp_path, args):
    (tmp_path / "mlflow.db").write_bytes(b"notes, not a database\n")
    result = cli(*args)
    assert result.exit_code == 2
    assert result.stderr.strip().splitlines() == [
        f"error: {tmp_path / 'mlflow.db'} is not an MLflow sqlite store: file is not a database"
    ]
    assert (tmp_path / "mlflow.db").read_bytes() == b"notes, not a database\n"
    assert sorted(os.listdir(tmp_path)) == [".tactile_tune", "mlflow.db"]  # no ray_results


def test_a_read_only_working_directory_names_the_path(cli, tmp_path, monkeypatch):
    # mode 0o555 binds everyone but root, who may write anywhere but in /proc
    where = tmp_path / "ro"
    if os.geteuid() == 0:
        where = "/proc"
    else:
        where.mkdir(mode=0o555)
    monkeypatch.chdir(where)
    result = cli(*GOOD)
    assert result.exit_code == 2
    assert result.stderr.strip().splitlines() == [
        f"error: tracking store sqlite:///{where}/mlflow.db is not writable: cannot create files in {where} "
        f"({'no such file or directory' if where == '/proc' else 'permission denied'})"
    ]


def test_a_database_store_without_its_driver_is_one_line_without_the_password(cli):
    pytest.importorskip("sqlalchemy")
    result = cli("status", "x", "--tracking-uri", "postgresql://u:secret@127.0.0.1:1/db")
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "secret" not in lines[0]
    assert lines[0].startswith("error: tracking store postgresql://u:***@127.0.0.1:1/db ")
    assert "needs the database driver 'psycopg'" in lines[0] or "is unreachable" in lines[0]


def test_shots_beyond_the_synthetic_set_are_refused_before_it_is_generated(tmp_path, monkeypatch):
    # It took 40 s, 1 GB and left a 220 MB cache behind (.tactile_tune/data/materials_*.npz).
    monkeypatch.chdir(tmp_path)
    start = time.perf_counter()
    result = CliRunner().invoke(main, ["run", "nshot", "--quiet", "--shots", "300000"])
    assert time.perf_counter() - start < 3
    assert result.exit_code == 2
    assert result.stderr.strip().splitlines() == [
        "error: --shots 300000 is too large: the smallest class has 100 samples, so n can be at most 99"
    ]
    assert os.listdir(tmp_path) == []  # no cache, no store, no Ray Tune state


@pytest.mark.parametrize("answer, accepted", [("n", False), ("y", True), ("", False)])
def test_overwrite_on_a_terminal_asks_first(answer, accepted, monkeypatch):
    """A real pseudo-terminal on stdin: the question is asked there, and only 'y' goes on."""
    from tactile_tune.cli import _ask_before_discarding

    master, slave = os.openpty()
    with os.fdopen(slave, "r") as tty:
        monkeypatch.setattr(sys, "stdin", tty)
        os.write(master, f"{answer}\n".encode())
        if accepted:
            _ask_before_discarding("--overwrite discards sweep 'x'")
        else:
            with pytest.raises(InputError, match="nothing discarded"):
                _ask_before_discarding("--overwrite discards sweep 'x'")
    os.close(master)


def test_overwrite_in_a_script_needs_yes(monkeypatch):
    from tactile_tune.cli import _ask_before_discarding

    monkeypatch.setattr(sys, "stdin", open(os.devnull))
    with pytest.raises(InputError, match=r"discards sweep 'x'\. In a script, add --yes to confirm"):
        _ask_before_discarding("--overwrite discards sweep 'x'")


def test_version_prints_the_installed_package_version():
    from importlib.metadata import version

    result = CliRunner().invoke(main, ["--version"])
    assert result.exit_code == 0
    assert result.output.strip() == f"tactile-tune, version {version('tactile-tune')}"


@pytest.mark.parametrize("flag, expected", [([], True), (["--no-register"], False), (["--register"], True)])
def test_register_is_on_unless_no_register(flag, expected, monkeypatch):
    import tactile_tune.orchestrator.sweep as sweep

    seen = {}

    def stop(space, plan, opts):
        seen["register"] = opts.register
        raise InputError("stopped before the sweep")

    monkeypatch.setattr(sweep, "run_sweep", stop)
    result = CliRunner().invoke(main, GOOD + flag)
    assert result.exit_code == 2 and "stopped before the sweep" in result.output
    assert seen == {"register": expected}


def test_an_eof_inside_a_command_is_not_passed_off_as_an_abort(monkeypatch):
    """Click turns any EOFError into Abort ("aborted", 130): one from a library, not from a
    prompt, is a failure to show, as a cut-short Ray Tune state once was."""
    import tactile_tune.orchestrator.sweep as sweep

    def stop(space, plan, opts):
        raise EOFError("Ran out of input")

    monkeypatch.setattr(sweep, "run_sweep", stop)
    result = CliRunner().invoke(main, GOOD)
    assert isinstance(result.exception, EOFError) and "aborted" not in result.output


def test_list_imports_neither_torch_nor_ray_nor_mlflow():
    # `tactile-tune list` reads the registries' declarations, so it answers without the heavy
    # imports (torch alone takes over a second); what it lists is still every registered name.
    code = (
        "import sys\n"
        "from click.testing import CliRunner\n"
        "from tactile_tune.cli import main\n"
        "r = CliRunner().invoke(main, ['list'])\n"
        "print(r.exit_code, sorted(m for m in ('torch', 'ray', 'mlflow') if m in sys.modules))\n"
        "print(r.output)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    head, listing = out.split("\n", 1)
    assert head == "0 []"
    from tactile_tune.methods.registry import method_names
    from tactile_tune.models.registry import model_names

    for name in [*all_spaces(), *model_names(), *method_names()]:
        assert name in listing
