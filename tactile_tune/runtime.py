"""Where a trial computes: the GPU Ray gave it, else the CPU with its share of threads,
and in which precision."""

from __future__ import annotations

import contextlib
import os
import platform
import resource
import time
import warnings
from pathlib import Path

import numpy as np
import torch


def trial_device(threads: int = 1) -> torch.device:
    """Set torch's threads to the trial's CPUs and pick its device.

    CUDA exactly when Ray gave the trial a GPU (a fraction included:
    ``--gpus-per-trial 0.25`` packs four trials on one card).  Not just
    ``torch.cuda.is_available()``: in Ray 2.60 a trial given no GPU still sees
    every GPU of its node (Ray leaves ``CUDA_VISIBLE_DEVICES`` alone at zero,
    ray-project/ray#54868), and would use one Ray never reserved for it.
    Outside Ray (benchmarks, tests) CUDA is used when present.

    One thread per CPU Ray gave the trial (outside Ray, ``threads``): more threads than
    cores collapse OpenMP's hand-offs on a shared machine.
    """
    torch.set_num_threads(_cpus(threads))
    gpus = _ray_gpus()
    cuda = torch.cuda.is_available() and (gpus is None or len(gpus) > 0)
    return torch.device("cuda" if cuda else "cpu")


def shared_tensor(array: np.ndarray) -> torch.Tensor:
    """A tensor on the array's memory, without torch's warning that it is read-only.

    Arrays a trial gets from Ray's object store are read-only views shared by
    the trials of a node; the trainables never write to them.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="The given NumPy array is not writable")
        return torch.from_numpy(array)


def device_label(device: torch.device) -> str:
    """What the run records as ``tactile_tune.device``: ``cpu`` or ``cuda:<card name>``."""
    if device.type != "cuda":
        return device.type
    return f"cuda:{torch.cuda.get_device_name(device)}"


def _ray_gpus() -> list | None:
    """The GPU ids Ray assigned to this trial, or None outside a Ray worker."""
    import ray

    return ray.get_gpu_ids() if ray.is_initialized() else None


def _cpus(threads: int) -> int:
    import ray

    if ray.is_initialized():
        cpus = ray.get_runtime_context().get_assigned_resources().get("CPU")
        if cpus:
            return max(1, int(cpus))
    return max(1, int(threads))


PRECISIONS = ("auto", "fp32", "bf16", "fp16")

# Set to 1: every device counts as one without native bf16, so ``auto`` resolves to fp32 and
# ``bf16`` is refused, as on a CPU without bf16 units. It lets a machine that has them run a
# sweep, or the whole test suite, the way such a CPU does (docs/testing.md). Read in the trial's
# own process: a local Ray's workers inherit it from the command; a cluster's nodes need it in
# their own environment.
NO_BF16_ENV = "TACTILE_TUNE_NO_BF16"


def native_bf16(device: torch.device) -> bool:
    """Whether ``device`` multiplies bf16 matrices in hardware.

    On CUDA, ``torch.cuda.is_bf16_supported()``.  On a CPU, what torch's own CPU
    probe reports: AVX512-BF16 or AMX tiles (``torch.cpu``'s capability checks,
    the ones oneDNN's bf16 kernels depend on).  Without either, bf16 is emulated
    and slower than fp32.  False for every device where ``TACTILE_TUNE_NO_BF16=1``.
    """
    if os.environ.get(NO_BF16_ENV, "") == "1":
        return False
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    cpu = torch.cpu
    return any(
        getattr(cpu, probe, lambda: False)() for probe in ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
    )


def bf16_path(device: torch.device) -> str | None:
    """The device's native bf16 path: ``cuda``, ``amx`` (AMX tiles), ``avx512_bf16``, or None."""
    if not native_bf16(device):
        return None
    if device.type == "cuda":
        return "cuda"
    return "amx" if getattr(torch.cpu, "_is_amx_tile_supported", lambda: False)() else "avx512_bf16"


def resolve_precision(requested: str, device: torch.device, bf16_paths: tuple[str, ...] | None = None) -> str:
    """``auto`` -> ``bf16`` where the device has it natively (and, given ``bf16_paths``, by one
    of those paths: where bf16 was measured not to move the results), else ``fp32``; the others
    are checked.

    Raises:
        RuntimeError: fp16 off CUDA, or bf16 on a device without native bf16 (a trial
            scheduled on such a node fails with this message instead of crawling).
    """
    if requested == "auto":
        path = bf16_path(device)
        return "bf16" if path is not None and (bf16_paths is None or path in bf16_paths) else "fp32"
    if requested == "fp16" and device.type != "cuda":
        raise RuntimeError("precision fp16 needs a CUDA GPU; use bf16 or fp32 on a CPU")
    if requested == "bf16" and not native_bf16(device):
        raise RuntimeError(f"precision bf16: this {device.type} has no native bf16; use fp32")
    return requested


def autocast(device: torch.device, precision: str):
    """The forward pass's context: ``torch.autocast`` in bf16 or fp16, nothing for fp32."""
    if precision == "fp32":
        return contextlib.nullcontext()
    return torch.autocast(device.type, dtype=torch.bfloat16 if precision == "bf16" else torch.float16)


class ProcessUsage:
    """The trial process's own CPU and memory (and GPU memory where it has a GPU), per epoch:
    ``sys_cpu_percent`` (CPU time over wall time since the last call, 100 = one core busy),
    ``sys_rss_mb`` and ``sys_gpu_mem_mb`` (peak allocated since the last call).  The driver's
    writer logs them as MLflow's ``system/*`` metrics; one call costs microseconds
    (docs/benchmarks.md, "System metrics")."""

    def __init__(self, device=None):
        self.device = device
        self.cpu, self.wall = _cpu_seconds(), time.perf_counter()

    def since_last(self) -> dict[str, float]:
        cpu, wall = _cpu_seconds(), time.perf_counter()
        out = {
            "sys_cpu_percent": 100.0 * (cpu - self.cpu) / max(wall - self.wall, 1e-9),
            "sys_rss_mb": _rss_bytes() / 2**20,
        }
        if getattr(self.device, "type", None) == "cuda":
            out["sys_gpu_mem_mb"] = torch.cuda.max_memory_allocated(self.device) / 2**20
            torch.cuda.reset_peak_memory_stats(self.device)
        self.cpu, self.wall = cpu, wall
        return out


def _cpu_seconds() -> float:
    t = os.times()  # this process's user and system time, all its threads
    return t.user + t.system


def _rss_bytes() -> int:
    """The resident set now (Linux's /proc), else the peak the kernel reports."""
    try:
        with open("/proc/self/statm", "rb") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return peak if os.uname().sysname == "Darwin" else peak * 1024


def cpu_info() -> tuple[str, frozenset[str]]:
    """The first CPU's model name and flags, as /proc/cpuinfo gives them (where it does not:
    ``platform.processor()`` or "CPU", and no flags)."""
    found: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            found.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    model = found.get("model name") or platform.processor() or "CPU"
    return model, frozenset(found.get("flags", "").split())
