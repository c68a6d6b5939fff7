"""Peak memory of a sweep's driver and its trial workers, with 1 and 2 trials at once.

Runs ``tactile-tune run glove_grid --profile quick --study nframes`` (6 trials) twice, at
``--max-concurrent 1`` and ``2``, each in a fresh folder with its own local Ray, and samples
every 0.2 s:
- RSS and PSS of the driver (the CLI process);
- RSS and PSS of every trial worker (``ray::ImplicitFunc``).

PSS counts a page shared by k processes as 1/k. So if the data reached the workers through
Ray's shared-memory object store and is not copied per trial, the workers' summed PSS grows
by much less than 2x from 1 to 2 concurrent trials.

    python bench/memory.py
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from targets import measure, verdict

CMD = [sys.executable, "-m", "tactile_tune.cli", "run", "glove_grid", "--profile", "quick", "--study", "nframes"]


def _mem(pid: int) -> tuple[int, int]:
    """(RSS, PSS) in bytes, from /proc/<pid>/smaps_rollup."""
    rss = pss = 0
    try:
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
            if line.startswith("Rss:"):
                rss = int(line.split()[1]) * 1024
            elif line.startswith("Pss:"):
                pss = int(line.split()[1]) * 1024
    except OSError:
        pass
    return rss, pss


def _workers() -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if (d / "cmdline").read_bytes().startswith(b"ray::ImplicitFunc"):
                    out.append(int(d.name))
            except OSError:
                continue
    return out


def sweep_memory(concurrent: int) -> dict:
    with tempfile.TemporaryDirectory() as d:
        cache = Path.cwd() / ".tactile_tune"
        if cache.exists():
            (Path(d) / ".tactile_tune").symlink_to(cache.resolve(), target_is_directory=True)
        env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true", "RAY_USAGE_STATS_ENABLED": "0"}
        proc = subprocess.Popen(
            [*CMD, "--max-concurrent", str(concurrent)],
            cwd=d,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        peak = {"driver_rss": 0, "driver_pss": 0, "worker_rss": 0, "worker_pss": 0, "workers_pss_sum": 0}
        stop = threading.Event()

        def sample():
            while not stop.is_set():
                rss, pss = _mem(proc.pid)
                peak["driver_rss"], peak["driver_pss"] = max(peak["driver_rss"], rss), max(peak["driver_pss"], pss)
                mems = [_mem(p) for p in _workers()]
                if mems:
                    peak["worker_rss"] = max(peak["worker_rss"], max(m[0] for m in mems))
                    peak["worker_pss"] = max(peak["worker_pss"], max(m[1] for m in mems))
                    peak["workers_pss_sum"] = max(peak["workers_pss_sum"], sum(m[1] for m in mems))
                time.sleep(0.2)

        t = threading.Thread(target=sample, daemon=True)
        t0 = time.monotonic()
        t.start()
        rc = proc.wait()
        stop.set()
        t.join()
        if rc != 0:
            sys.exit(f"the sweep failed (exit {rc})")
        return {**peak, "wall_s": time.monotonic() - t0}


def main() -> None:
    one, two = sweep_memory(1), sweep_memory(2)
    mb = 1024**2
    print(
        "| max concurrent | wall s | driver RSS MB | driver PSS MB | worker RSS MB | worker PSS MB "
        "| all workers PSS MB |"
    )
    print("|---|---|---|---|---|---|---|")
    for n, r in ((1, one), (2, two)):
        print(
            f"| {n} | {r['wall_s']:.0f} | {r['driver_rss'] / mb:.0f} | {r['driver_pss'] / mb:.0f} | "
            f"{r['worker_rss'] / mb:.0f} | {r['worker_pss'] / mb:.0f} | {r['workers_pss_sum'] / mb:.0f} |"
        )
    print(
        f"all workers' PSS, 2 concurrent / 1: {two['workers_pss_sum'] / one['workers_pss_sum']:.2f}x; "
        f"wall, 1 / 2 concurrent: {one['wall_s'] / two['wall_s']:.2f}x"
    )
    for n, r in ((1, one), (2, two)):
        measure(f"quick nframes study, {n} trial(s) at once: driver peak RSS", r["driver_rss"] / mb, "MB")
        measure(f"quick nframes study, {n} trial(s) at once: all workers' peak PSS", r["workers_pss_sum"] / mb, "MB")
    measure("all workers' peak PSS, 2 trials at once / 1", two["workers_pss_sum"] / one["workers_pss_sum"], "x")
    verdict()


if __name__ == "__main__":
    main()
