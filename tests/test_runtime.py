import os

import pytest
import torch

from tactile_tune import runtime
from tactile_tune.runtime import autocast, native_bf16, resolve_precision

CPU = torch.device("cpu")


def test_auto_follows_what_torch_reports_for_this_cpu(monkeypatch):
    monkeypatch.delenv(runtime.NO_BF16_ENV, raising=False)  # a suite run under it (docs/testing.md)
    probes = (torch.cpu._is_avx512_bf16_supported(), torch.cpu._is_amx_tile_supported())
    assert native_bf16(CPU) == any(probes)
    assert resolve_precision("auto", CPU) == ("bf16" if any(probes) else "fp32")
    assert resolve_precision("fp32", CPU) == "fp32"


def test_a_cpu_without_bf16_units_gets_fp32_from_auto_and_refuses_bf16(monkeypatch):
    monkeypatch.setattr(runtime.torch.cpu, "_is_avx512_bf16_supported", lambda: False)
    monkeypatch.setattr(runtime.torch.cpu, "_is_amx_tile_supported", lambda: False)
    assert resolve_precision("auto", CPU) == "fp32"
    with pytest.raises(RuntimeError, match="no native bf16"):
        resolve_precision("bf16", CPU)


def test_the_no_bf16_variable_makes_this_cpu_one_without_bf16_units(monkeypatch):
    # Whatever this CPU has: with the variable set, auto is fp32 and bf16 is refused.
    monkeypatch.setattr(runtime.torch.cpu, "_is_avx512_bf16_supported", lambda: True)
    monkeypatch.setenv(runtime.NO_BF16_ENV, "1")
    assert not native_bf16(CPU)
    assert resolve_precision("auto", CPU) == "fp32"
    with pytest.raises(RuntimeError, match="no native bf16"):
        resolve_precision("bf16", CPU)
    monkeypatch.setenv(runtime.NO_BF16_ENV, "0")  # only 1 turns it on
    assert native_bf16(CPU) and resolve_precision("auto", CPU) == "bf16"


def test_fp16_needs_cuda():
    with pytest.raises(RuntimeError, match="needs a CUDA GPU"):
        resolve_precision("fp16", CPU)


def test_autocast_computes_in_the_asked_precision():
    conv = torch.nn.Conv2d(1, 2, 3)
    x = torch.rand(1, 1, 8, 8)
    with autocast(CPU, "fp32"):
        assert conv(x).dtype == torch.float32
    with autocast(CPU, "bf16"):
        assert conv(x).dtype == torch.bfloat16


def test_process_usage_reports_this_process_cpu_and_memory():
    from tactile_tune.runtime import ProcessUsage

    usage = ProcessUsage(torch.device("cpu"))
    # Some CPU time to count: os.times() ticks in 10 ms, which a fixed loop may not fill.
    start = sum(os.times()[:2])
    while sum(os.times()[:2]) - start < 0.05:
        sum(i * i for i in range(10_000))
    out = usage.since_last()
    assert set(out) == {"sys_cpu_percent", "sys_rss_mb"}  # no GPU number on a CPU
    assert out["sys_cpu_percent"] > 0 and out["sys_rss_mb"] > 10


@pytest.mark.parametrize(
    "avx512_bf16, amx, path, glove_auto",
    [
        (True, False, "avx512_bf16", "bf16"),
        (True, True, "amx", "fp32"),
        (False, True, "amx", "fp32"),
        (False, False, None, "fp32"),
    ],
)
def test_glove_auto_trains_in_bf16_only_on_the_path_where_it_was_measured_faithful(
    monkeypatch, avx512_bf16, amx, path, glove_auto
):
    from tactile_tune.trainables.glove import GLOVE_BF16_PATHS

    monkeypatch.delenv(runtime.NO_BF16_ENV, raising=False)
    monkeypatch.setattr(runtime.torch.cpu, "_is_avx512_bf16_supported", lambda: avx512_bf16)
    monkeypatch.setattr(runtime.torch.cpu, "_is_amx_tile_supported", lambda: amx)
    assert runtime.bf16_path(CPU) == path
    assert resolve_precision("auto", CPU, GLOVE_BF16_PATHS) == glove_auto
    # without paths (nshot's auto) any native bf16 trains in it; bf16 asked for is bf16 on both paths
    assert resolve_precision("auto", CPU) == ("bf16" if path else "fp32")
    if path:
        assert resolve_precision("bf16", CPU, GLOVE_BF16_PATHS) == "bf16"


def test_glove_auto_trains_longer_trials_than_measured_in_fp32(monkeypatch):
    """On the measured path, ``auto`` is bf16 up to the longest length measured there, fp32
    beyond it; a precision asked for by name is kept at any length."""
    from tactile_tune.configs import GloveTrial
    from tactile_tune.trainables.glove import GLOVE_BF16_MAX_EPOCHS, glove_precision

    base = {"arch": "resnet10_v1", "lr": 1e-3, "batch_size": 8, "dropout": 0.1, "n_frames": 1, "lr_period": 1e3}

    def trial(**values):
        return GloveTrial.of(**base, seed=0, **values)

    monkeypatch.delenv(runtime.NO_BF16_ENV, raising=False)
    monkeypatch.setattr(runtime.torch.cpu, "_is_avx512_bf16_supported", lambda: True)
    monkeypatch.setattr(runtime.torch.cpu, "_is_amx_tile_supported", lambda: False)
    cap = GLOVE_BF16_MAX_EPOCHS
    assert glove_precision(trial(precision="auto", epochs=cap), CPU) == "bf16"
    assert glove_precision(trial(precision="auto", epochs=cap + 1), CPU) == "fp32"
    assert glove_precision(trial(precision="bf16", epochs=200), CPU) == "bf16"
    assert glove_precision(trial(epochs=3), CPU) == "fp32"  # a record from before the option


def test_cpu_info_reads_the_first_cpus_model_and_flags(monkeypatch, tmp_path):
    from tactile_tune import runtime

    fake = tmp_path / "cpuinfo"
    fake.write_text(
        "processor\t: 0\nmodel name\t: Some CPU 9000\nflags\t\t: fpu avx2 amx_tile\n\n"
        "processor\t: 1\nmodel name\t: Other\nflags\t\t: fpu\n"
    )
    monkeypatch.setattr(runtime, "Path", lambda _: fake)
    assert runtime.cpu_info() == ("Some CPU 9000", frozenset({"fpu", "avx2", "amx_tile"}))
    monkeypatch.setattr(runtime, "Path", lambda _: tmp_path / "missing")
    model, flags = runtime.cpu_info()
    assert model and flags == frozenset()
