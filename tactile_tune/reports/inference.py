"""Inference time per sample of a glove model on this machine's device."""

from __future__ import annotations

import platform
import statistics
import time
from pathlib import Path

import torch

from tactile_tune.models.registry import create_model

N_CLASSES = 27  # the STAG classes; the output layer barely matters for the time


def device_name(device: str | None = None) -> str:
    device = device or ("cuda" if torch.cuda.is_available() else "cpu")
    if device.startswith("cuda"):
        return f"GPU {torch.cuda.get_device_name()}"
    model = platform.processor() or "CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"CPU {model}, {torch.get_num_threads()} torch threads"


@torch.inference_mode()
def time_per_sample(
    arch: str, n_frames: int, batches=(1, 16), min_seconds: float = 0.3, min_reps: int = 3, max_reps: int = 50
) -> dict:
    """Median seconds per sample of ``model(x)`` at each batch size (after one warm-up call)."""
    device = "cuda" if torch.cuda.is_available() else "cpu"
    model = create_model(arch, n_classes=N_CLASSES, n_frames=n_frames, dropout=0.4).to(device).eval()
    out = {"device": device_name(device)}
    for b in batches:
        x = torch.rand(b, n_frames, 32, 32, device=device)
        model(x)
        times, start = [], time.perf_counter()
        while len(times) < min_reps or (time.perf_counter() - start < min_seconds and len(times) < max_reps):
            t0 = time.perf_counter()
            model(x)
            if device == "cuda":
                torch.cuda.synchronize()
            times.append(time.perf_counter() - t0)
        out[f"batch{b}"] = statistics.median(times) / b
    return out
