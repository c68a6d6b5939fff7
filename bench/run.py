"""Run the performance checks and keep what they measured as data.

Each script named in :data:`CHECKS` measures one or more performance targets against a baseline
measured in the same run (``targets.check``). This runs them one after another, each in a fresh
process with its default arguments, on this machine as it is, and writes one JSON file: the
machine (CPU model and the flags that decide torch's kernels), the versions, and per script its
exit status, wall seconds and checks. ``bench/tables.py`` turns such files into the tables of
``docs/benchmarks.md``.

    python bench/run.py [--only train_throughput,system_metrics] [--out bench/results/FILE.json]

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
    out = work / f"{name}.json"
    env = {**os.environ, "BENCH_TARGETS_JSON": str(out)}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, str(HERE / f"{name}.py")], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    checks = json.loads(out.read_text()) if out.exists() else []
    tail = (proc.stdout + proc.stderr).strip().splitlines()[-3:]
    return {"rc": proc.returncode, "wall_s": round(wall, 1), "checks": checks, **({} if checks else {"tail": tail})}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", help="comma-separated names from CHECKS (default: all)")
    ap.add_argument("--out", type=Path, help="the JSON file (default: bench/results/<UTC time>.json)")
    a = ap.parse_args()
    names = CHECKS if not a.only else tuple(n.strip() for n in a.only.split(","))
    unknown = [n for n in names if n not in CHECKS]
    if unknown:
        sys.exit(f"unknown check {unknown[0]!r}; known: {', '.join(CHECKS)}")
    started = dt.datetime.now(dt.UTC)
    out = a.out or HERE / "results" / f"{started:%Y-%m-%dT%H%M}Z.json"
    record = {"started": started.isoformat(timespec="seconds"), "machine": machine(), "versions": versions()}
    record["scripts"] = {}
    with tempfile.TemporaryDirectory() as work:
        for name in names:
            print(f"{name} ...", flush=True)
            record["scripts"][name] = res = run_one(name, Path(work))
            for c in res["checks"]:
                print(f"  {c['target']} {c['op']} {c['limit']:g}: {c['value']:.3f} {'met' if c['met'] else 'NOT met'}")
            if not res["checks"]:
                print(f"  no check written (exit {res['rc']}): {' | '.join(res['tail'])}")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
