"""Run the performance checks and keep what they measured as data.

Each script named in :data:`CHECKS` measures one or more performance targets against a baseline
measured in the same run (``targets.check``); each named in :data:`MEASURES` measures numbers
the code and the docs decide by, with no target (``targets.measure``). This runs the checks (or
the scripts ``--only`` names, of either list) one after another, each in a fresh process with
its default arguments, on this machine as it is, and writes one JSON file: the machine (CPU
model and the flags that decide torch's kernels), the versions, and per script its exit status,
wall seconds, checks and measurements. ``bench/tables.py`` turns such files into the tables of
``docs/benchmarks.md``.

    python bench/run.py [--only train_throughput,projection] [--out bench/results/FILE.json]

Run it alone on the machine: the ratios hold on a busy machine better than seconds do, but two
benchmarks at once share the cores.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
# The scripts that check targets, cheapest first (orchestration runs the quick grid three ways).
CHECKS = (
    "system_metrics",
    "epochs_amortisation",
    "train_throughput",
    "tactnet_throughput",
    "nshot_methods_all",
    "driver_scale",
    "fixed_costs",
    "orchestration",
)
# The measurements without a target, cheapest first; run with --only (memory runs the quick
# nframes study twice, precision trains a ResNet10-v1 for three epochs).
MEASURES = ("projection", "nshot_precision", "step_flops", "precision", "memory")
FLAGS = ("avx2", "avx512f", "avx512_bf16", "amx_tile", "amx_bf16")


def machine() -> dict:
    """The CPU as /proc/cpuinfo names it, the flags that decide torch's kernels, the cores."""
    from tactile_tune.runtime import cpu_info

    model, flags = cpu_info()
    return {"cpu": model, "flags": [f for f in FLAGS if f in flags], "cores": os.cpu_count()}


def versions() -> dict:
    from importlib.metadata import version

    return {"python": platform.python_version(), **{p: version(p) for p in ("torch", "ray", "mlflow")}}


def run_one(name: str, work: Path) -> dict:
    """Run one script in a fresh process; its exit status, wall seconds, checks and measures."""
    out = work / f"{name}.json"
    env = {**os.environ, "BENCH_TARGETS_JSON": str(out)}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, str(HERE / f"{name}.py")], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    written = json.loads(out.read_text()) if out.exists() else {}
    checks, measures = written.get("checks", []), written.get("measures", [])
    tail = (proc.stdout + proc.stderr).strip().splitlines()[-3:]
    return {
        "kind": "measures" if name in MEASURES else "checks",
        "rc": proc.returncode,
        "wall_s": round(wall, 1),
        "checks": checks,
        "measures": measures,
        **({} if checks or measures else {"tail": tail}),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", help="comma-separated names from CHECKS or MEASURES (default: every check)")
    ap.add_argument("--out", type=Path, help="the JSON file (default: bench/results/<UTC time>.json)")
    a = ap.parse_args()
    names = CHECKS if not a.only else tuple(n.strip() for n in a.only.split(","))
    unknown = [n for n in names if n not in (*CHECKS, *MEASURES)]
    if unknown:
        sys.exit(f"unknown benchmark {unknown[0]!r}; known: {', '.join((*CHECKS, *MEASURES))}")
    started = dt.datetime.now(dt.UTC)
    out = a.out or HERE / "results" / f"{started:%Y-%m-%dT%H%M}Z.json"
    record = {"started": started.isoformat(timespec="seconds"), "machine": machine(), "versions": versions()}
    record["scripts"] = {}
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as work:
        for name in names:
            print(f"{name} ...", flush=True)
            record["scripts"][name] = res = run_one(name, Path(work))
            out.write_text(json.dumps(record, indent=1) + "\n")  # after each: a stopped run keeps what it measured
            for c in res["checks"]:
                print(f"  {c['target']} {c['op']} {c['limit']:g}: {c['value']:.3f} {'met' if c['met'] else 'NOT met'}")
            for m in res["measures"]:
                print(f"  {m['what']}: {m['value']:.4g} {m['unit']}")
            if "tail" in res:
                print(f"  nothing written (exit {res['rc']}): {' | '.join(res['tail'])}")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
