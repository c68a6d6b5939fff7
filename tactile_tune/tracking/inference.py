"""Inference time per sample of a glove model on this machine's device, measured once at the
end of a sweep and recorded on its parent run (``inference.json``), where the report reads it:
a report rebuilt later, or on another machine, shows the same numbers."""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path

import torch

from tactile_tune.models.registry import create_model
from tactile_tune.runtime import cpu_info

N_CLASSES = 27  # the STAG classes; the output layer barely matters for the time
INFERENCE_FILE = "inference.json"  # on the sweep's parent run: {"rows": [...]}


def device_name(device: str | None = None) -> str:
    device = device or ("cuda" if torch.cuda.is_available() else "cpu")
    if device.startswith("cuda"):
        return f"GPU {torch.cuda.get_device_name()}"
    return f"CPU {cpu_info()[0]}, {torch.get_num_threads()} torch threads"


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


def record_inference(rec) -> None:
    """Time each (arch, N) of the sweep's finished trials that its record has no time for yet,
    and log the whole table on the parent run: a resumed sweep adds only its new shapes."""
    have = recorded_inference(rec) or []
    timed = {(r["arch"], r["n_frames"]) for r in have}
    shapes = sorted({(r.data.params["arch"], int(r.data.params["n_frames"])) for r in rec.finished} - timed)
    if not shapes:
        return
    rows = list(have)
    for arch, n in shapes:
        t = time_per_sample(arch, n)
        rows.append(
            {
                "arch": arch,
                "n_frames": n,
                "s_per_sample_batch1": t["batch1"],
                "s_per_sample_batch16": t["batch16"],
                "device": t["device"],
            }
        )
    rows.sort(key=lambda r: (r["arch"], r["n_frames"]))
    rec.client.log_dict(rec.parent.info.run_id, {"rows": rows}, INFERENCE_FILE)


def recorded_inference(rec) -> list[dict] | None:
    """The parent run's recorded inference times; None for a sweep that has none (recorded
    before they were, or ended with no finished trial)."""
    from tactile_tune.errors import InputError

    try:
        path = rec.artifact(rec.parent, INFERENCE_FILE)
    except InputError:
        return None
    try:
        rows = json.loads(Path(path).read_text())["rows"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return rows if isinstance(rows, list) else None
