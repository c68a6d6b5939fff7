"""The CPU-safe parts of bench/gpu_check.sh: it parses, explains itself, refuses a machine
without a GPU, and its helper reads a real MLflow store and prints the table."""

import importlib.util
import subprocess
from pathlib import Path

import pytest
import torch
from mlflow.tracking import MlflowClient

BENCH = Path(__file__).parents[2] / "bench"


def _helper():
    spec = importlib.util.spec_from_file_location("gpu_check", BENCH / "gpu_check.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_script_parses_and_has_help():
    assert subprocess.run(["bash", "-n", str(BENCH / "gpu_check.sh")]).returncode == 0
    out = subprocess.run(["bash", str(BENCH / "gpu_check.sh"), "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "--gpus-per-trial 0.25 --amp" in out.stdout


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a GPU")
def test_the_script_refuses_a_machine_without_a_gpu(tmp_path):
    out = subprocess.run(["bash", str(BENCH / "gpu_check.sh")], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 2 and out.stderr.startswith("error: torch sees no CUDA GPU")
    assert list(tmp_path.iterdir()) == []


def test_verify_wants_every_trial_finished_on_cuda(tmp_path, capsys):
    db = tmp_path / "mlflow.db"
    client = MlflowClient(f"sqlite:///{db}")
    exp = client.create_experiment("glove_grid")
    for name, device in (("a", "cuda:NVIDIA H100 80GB HBM3"), ("b", "cpu")):
        run = client.create_run(
            exp,
            run_name=name,
            tags={"tactile_tune.role": "trial", "tactile_tune.sweep": "s", "tactile_tune.device": device},
        )
        client.set_terminated(run.info.run_id)
    gpu_check = _helper()
    assert gpu_check.verify(str(db), ["s"]) == 1
    out = capsys.readouterr().out
    assert "ok   s / a: FINISHED on cuda:NVIDIA H100" in out and "FAIL s / b: FINISHED on cpu" in out
    assert gpu_check.verify(str(db), ["missing"]) == 1


def test_the_table_reports_what_packing_gains():
    table = _helper().table([("resnet18", {1: 10.0, 4: 20.0})], samples=36531)
    lines = table.splitlines()
    assert lines[0] == (
        "| model | s/epoch, 1 trial on the GPU | s/epoch, 4 trials on the GPU | throughput x4 packed vs alone |"
    )
    assert lines[2] == "| resnet18 | 10.0 | 20.0 | 2.00x |"  # 4 epochs in twice the time
