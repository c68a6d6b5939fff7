"""Fixed costs of a short sweep: where the wall time of ``tactile-tune run`` goes.

Runs ``tactile-tune run glove_grid --profile quick --study lr`` (12 trials) in a
fresh process in a temp folder whose data and K-means are already cached, so
what is measured is the tool's own cost and not data generation.  The process
is the real command with timers wrapped around its phases (imports, the data,
Ray's start, the Tune loop, the report, Ray's shutdown); nothing else changes.

Efficiency is the issue's formula: the sum of the child runs' durations in
MLflow (start to end, records included) over slots x the wall of the whole
command; also given with the trials' own clocks (Ray's ``time_total_s``).

    python bench/fixed_costs.py [--study lr] [--cold] [--repeats 4]

Target (issue 13): efficiency >= 0.90 on the 12-trial ``--study lr`` sweep.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from targets import check, verdict

ENV = {"MLFLOW_DISABLE_TELEMETRY": "true", "RAY_USAGE_STATS_ENABLED": "0", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}


def side(study: str, marks: Path, repeats: int | None) -> None:
    """The command itself, with phase timestamps written to ``marks`` at exit."""
    import atexit

    stamps: list[tuple[str, float]] = [("process", float(os.environ["TT_BENCH_T0"])), ("python", time.time())]
    atexit.register(lambda: marks.write_text(json.dumps(stamps + [("exit", time.time())])))

    def timer(fn, label: str):
        def timed(*a, **k):
            stamps.append((f"{label} start", time.time()))
            try:
                return fn(*a, **k)
            finally:
                stamps.append((f"{label} end", time.time()))

        return timed

    def wrap(module, name: str, label: str) -> None:
        setattr(module, name, timer(getattr(module, name), label))

    from tactile_tune import cli, reports
    from tactile_tune.orchestrator import glove_space, ray_session, sweep
    from tactile_tune.tracking import store

    stamps.append(("imported", time.time()))
    glove_space.SPACE = dataclasses.replace(glove_space.SPACE, prepare=timer(glove_space.SPACE.prepare, "data"))
    wrap(ray_session, "connect", "ray start")
    connect = ray_session.connect

    def connect_then_mark(*a, **k):  # atexit runs last-in first: this one before Ray's shutdown
        out = connect(*a, **k)
        atexit.register(lambda: stamps.append(("atexit", time.time())))
        return out

    ray_session.connect = connect_then_mark
    wrap(store, "experiment_id", "mlflow store")
    wrap(sweep, "_finish", "finish")
    wrap(sweep, "fit_job", "tune loop")
    wrap(reports, "publish", "report")
    sys.argv = [
        "tactile-tune",
        "run",
        "glove_grid",
        "--profile",
        "quick",
        "--study",
        study,
        "--name",
        "bench",
        *(["--set", f"repeats={repeats}"] if repeats else []),
    ]
    cli.entry()


def phases(stamps: list[tuple[str, float]], trials: list[list[dict]], ended: float) -> list[tuple[str, float]]:
    at = {}
    for label, t in stamps:
        at.setdefault(label, t)  # the first of each (the sweep starts and stops Ray once)
    first = min(rows[0]["timestamp"] - rows[0]["time_this_iter_s"] for rows in trials)
    last = max(rows[-1]["timestamp"] for rows in trials)
    rows = [
        ("process start -> python runs", at["python"] - at["process"]),
        ("imports (cli, orchestrator)", at["imported"] - at["python"]),
        ("imports -> data (the plan)", at["data start"] - at["imported"]),
        ("cached data and K-means", at["data end"] - at["data start"]),
        ("the MLflow store (open, experiment)", at["mlflow store end"] - at["mlflow store start"]),
        ("Ray's start", at["ray start end"] - at["ray start start"]),
        ("Tune loop start -> first trial's clock", first - at["tune loop start"]),
        ("trials (first clock -> last report)", last - first),
        ("last report -> Tune loop returns (records)", at["tune loop end"] - last),
        ("Tune loop returns -> report", at["report start"] - at["tune loop end"]),
        ("report (tables, plots, logged)", at["report end"] - at["report start"]),
        ("report -> finish returns", at["finish end"] - at["report end"]),
        ("finish returns -> exit handlers (summary printed)", at["atexit"] - at["finish end"]),
        ("exit handlers (Ray's shutdown)", at["exit"] - at["atexit"]),
        ("interpreter teardown -> process gone", ended - at["exit"]),
    ]
    rows.append(("whole command", ended - at["process"]))
    accounted = sum(v for k, v in rows[:-1])
    rows.insert(-1, ("the rest (between the phases above)", rows[-1][1] - accounted))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--study", default="lr")
    ap.add_argument(
        "--cold", action="store_true", help="no cached data: the command generates the data and fits the K-means itself"
    )
    ap.add_argument("--repeats", type=int, help="repeats per value (--set repeats=N; quick: 3)")
    ap.add_argument("--side", type=Path, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.side:
        return side(a.study, a.side, a.repeats)
    sys.path.insert(0, str(Path(__file__).parent))
    import mlflow

    slots = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        from tactile_tune.orchestrator import glove_space
        from tactile_tune.search_spaces import glove_grid

        if not a.cold:
            glove_space.prepare(glove_grid.plan(a.study, "quick", {}, 1), None, work / ".tactile_tune")
        marks = work / "marks.json"
        t0 = time.time()
        subprocess.run(
            [
                sys.executable,
                str(Path(__file__).resolve()),
                "--study",
                a.study,
                "--side",
                str(marks),
                *(["--repeats", str(a.repeats)] if a.repeats else []),
            ],
            cwd=work,
            env={**os.environ, **ENV, "TT_BENCH_T0": str(t0)},
            check=True,
            stdout=subprocess.DEVNULL,
        )
        wall = time.time() - t0
        trials = []
        for f in sorted((work / "ray_results" / "bench").rglob("result.json")):
            rows = [json.loads(line) for line in f.read_text().splitlines() if line.strip()]
            if rows:
                trials.append(rows)
        client = mlflow.MlflowClient(f"sqlite:///{work}/mlflow.db")
        exp = client.get_experiment_by_name("glove_grid")
        kids = [r for r in client.search_runs([exp.experiment_id], "tags.`tactile_tune.role` = 'trial'")]
        run_s = sum((r.info.end_time - r.info.start_time) / 1000 for r in kids)
        clock_s = sum(rows[-1]["time_total_s"] for rows in trials)
        stamps = json.loads(marks.read_text())
    print(
        f"glove_grid quick --study {a.study}{' (cold: no cached data)' if a.cold else ''}: "
        f"{len(kids)} trials, {slots} slots, wall {wall:.1f} s"
    )
    print("| phase | seconds |")
    print("|---|---|")
    for label, s in phases(stamps, trials, t0 + wall):
        print(f"| {label} | {s:.1f} |")
    eff = run_s / (slots * wall)
    c0 = min(rows[0]["timestamp"] - rows[0]["time_this_iter_s"] for rows in trials)
    print(
        "trial timeline (s from the first clock): "
        + ", ".join(
            f"{rows[0]['timestamp'] - rows[0]['time_this_iter_s'] - c0:.0f}-{rows[-1]['timestamp'] - c0:.0f}"
            for rows in sorted(trials, key=lambda r: r[0]["timestamp"])
        )
    )
    print(f"child runs' durations {run_s:.1f} s; trials' own clocks {clock_s:.1f} s")
    print(
        f"efficiency (child run durations / (slots x wall)) {eff:.3f}; "
        f"with the trials' clocks {clock_s / (slots * wall):.3f}"
    )
    check("sweep efficiency, --study " + a.study, eff, ">=", 0.90)
    verdict()


if __name__ == "__main__":
    main()
