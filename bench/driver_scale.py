"""The sweep driver at cluster scale, simulated: the Tune loop and the one MLflow writer.

A sweep's driver runs Ray Tune's loop and is the only MLflow writer
(``MlflowSweepLogger``, a callback with a writer thread), so on a cluster it is
the part that can fall behind.  This runs the project's own ``fit_job`` (the same
Tuner: a grid of keyed trials, ``with_parameters``, ``reuse_actors``, the same
callbacks) on a ``ray.cluster_utils.Cluster`` of virtual nodes on 127.0.0.1,
against a real ``mlflow server`` (sqlite backend, on 127.0.0.1), over N trials
that train nothing: each reports the glove metrics once per epoch, a little
apart, then a checkpoint, whose file the artifact hook logs (``--log-model``
adds a tiny torch model through the project's ``log_torch_model``).

Measured, in the driver process: CPU seconds (getrusage, less this script's own
polling threads) and wall seconds per trial; the writer's lag, from a result's
``reported_at`` to that epoch being readable on the server (a thread follows a
sample of the child runs' histories), and at the end (the last report to the
last write done), with the writer's queue and the time of each write; the RSS
over finished trials; and, after the run, that every trial has one child
run whose metric histories hold each epoch exactly once.

    python bench/driver_scale.py --trials 100 [--nodes 4 --cpus 8 --json r100.json]
    python bench/driver_scale.py --table r100.json r1000.json   # one table of saved runs

Targets: end lag < 5 s; no trial lost or duplicated; driver RSS growing by less
than 10 KB per finished trial (least squares from 10 % of the trials on), i.e.
no growth linear in the number of trials.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import resource
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import tracemalloc
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from targets import check, verdict

for _k, _v in {
    "MLFLOW_DISABLE_TELEMETRY": "true",
    "RAY_USAGE_STATS_ENABLED": "0",
    "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
}.items():
    os.environ.setdefault(_k, _v)

METRICS = ("train_loss", "val_top1", "val_top3", "test_top1", "test_top3", "test_cluster_top1", "test_cluster_top3")
HISTORIES = (*METRICS, "reported_at", "epoch_seconds")  # "epoch" is the step, not a metric
LOOPBACK = {"node_ip_address": "127.0.0.1"}


# -- what runs in the trials and in the writer ------------------------------------
def idle_trial(config: dict, done: frozenset = frozenset()) -> None:
    """Trains nothing: the glove trainable's reports, one per epoch, then a checkpoint."""
    import ray
    from ray import tune

    from tactile_tune.trials import complete_spec

    cfg = complete_spec(config["trial"], tune.get_context().get_trial_id())
    if cfg["key"] in done:
        return
    for epoch in range(1, cfg["epochs"] + 1):
        time.sleep(cfg["sleep_s"])
        acc = epoch / cfg["epochs"] * (0.5 + cfg["seed"] % 50 / 100)
        result = {"epoch": epoch, "train_loss": 1.0 / epoch, **{m: acc for m in METRICS[1:]}}
        if epoch == 1:  # where it ran, as the glove trainable says once per start
            result["node"] = ray.get_runtime_context().get_node_id()
        result["reported_at"] = time.time()
        if epoch < cfg["epochs"]:
            tune.report(result)
            continue
        with tempfile.TemporaryDirectory() as d:
            Path(d, "state.json").write_text(json.dumps({"epoch": epoch, "seed": cfg["seed"]}))
            tune.report(result, checkpoint=tune.Checkpoint.from_directory(d))


def log_checkpoint(client, run_id: str, spec: dict, ckpt_dir: Path, model_id: str | None = None) -> None:
    """The artifact hook: the checkpoint's file, as the run's artifact."""
    client.log_artifact(run_id, str(ckpt_dir / "state.json"))


def log_checkpoint_and_model(client, run_id: str, spec: dict, ckpt_dir: Path, model_id: str | None = None) -> None:
    """The artifact hook with ``--log-model``: the file and a tiny torch model."""
    import torch

    from tactile_tune.tracking.model_logging import log_torch_model

    log_checkpoint(client, run_id, spec, ckpt_dir)
    log_torch_model(run_id, torch.nn.Linear(4, 2), "model", (1, 4), model_id)


# -- probes ---------------------------------------------------------------------
class Probe:
    """What the driver's callbacks saw: filled in by the instrumented writer below."""

    def __init__(self):
        self.logger = None
        self.completed = 0
        self.delivery: list[float] = []  # report -> driver callback, Ray's part of the lag
        self.last_report = 0.0
        self.backlog = 0  # writes still queued when Tune's loop ended
        self.fit_end = self.flushed = 0.0
        self.repaired: list[str] = []
        self.writes: list[tuple[str, float]] = []  # (what, seconds) of each write the writer made


PROBE = Probe()


def instrumented(base):
    """The project's ``MlflowSweepLogger``, unchanged, with timestamps taken around it."""

    class Probed(base):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            PROBE.logger = PROBE.logger or self

        def on_trial_result(self, iteration, trials, trial, result, **info):
            if "reported_at" in result:
                PROBE.delivery.append(time.time() - result["reported_at"])
                PROBE.last_report = max(PROBE.last_report, result["reported_at"])
            super().on_trial_result(iteration, trials, trial, result, **info)

        def on_trial_complete(self, iteration, trials, trial, **info):
            PROBE.completed += 1
            super().on_trial_complete(iteration, trials, trial, **info)

        def on_experiment_end(self, trials, **info):
            PROBE.fit_end, PROBE.backlog = time.time(), self.writer.backlog()
            super().on_experiment_end(trials, **info)  # waits for the queue to drain
            PROBE.flushed = time.time()

        def reconcile(self, results):
            PROBE.repaired = super().reconcile(results)
            return PROBE.repaired

    return Probed


def _one_unit(config: dict) -> float:
    """Every idle trial costs the same: the ETA's cost model."""
    return 1.0


def timed(with_retries):
    """The writer thread's write call (``writer.with_retries``), timed."""

    def write(fn, args, *rest):
        start = time.perf_counter()
        try:
            return with_retries(fn, args, *rest)
        finally:
            PROBE.writes.append((getattr(fn, "__name__", "?"), time.perf_counter() - start))

    return write


def rss() -> int:
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _ticks(stat: str) -> int:
    fields = stat.rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])  # utime + stime


def writer_ticks() -> dict[int, int]:
    out = {}
    for t in threading.enumerate():
        if t.name == "mlflow-writer" and t.native_id:
            with contextlib.suppress(OSError):
                out[t.native_id] = _ticks(Path(f"/proc/self/task/{t.native_id}/stat").read_text())
    return out


def session_cpu_s(sid: int) -> float:
    """CPU seconds of the live processes of one session (the mlflow server and its workers)."""
    ticks = 0
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError, IndexError, ValueError):
            text = stat.read_text()
            if int(text.rsplit(")", 1)[1].split()[3]) == sid:
                ticks += _ticks(text)
    return ticks / os.sysconf("SC_CLK_TCK")


class Sampler(threading.Thread):
    """Every 0.5 s: finished trials, driver RSS, the writer's queue and CPU."""

    def __init__(self):
        super().__init__(name="rss-sampler", daemon=True)
        self.stop, self.rows, self.writer, self.cpu_s = threading.Event(), [], {}, 0.0

    def run(self):
        while not self.stop.is_set():
            lg = PROBE.logger
            self.rows.append((time.time(), PROBE.completed, rss(), lg.writer.backlog() if lg else 0))
            self.writer.update(writer_ticks())
            self.stop.wait(0.5)
        self.cpu_s = time.thread_time()


class Poller(threading.Thread):
    """Reads the server as a user would, for a sample of the trials (one in ``every``): the
    ``reported_at`` history of each sampled run, until it holds all epochs.  A step first
    seen at t was readable at most ``t - reported_at`` after its report."""

    def __init__(self, uri: str, every_s: float, sample_every: int, epochs: int):
        super().__init__(name="lag-poller", daemon=True)
        self.uri, self.every_s, self.sample_every, self.epochs = uri, every_s, sample_every, epochs
        self.stop = threading.Event()
        self.samples: list[tuple[int, float]] = []  # (finished trials then, lag s)
        self.rounds: list[float] = []
        self.sampled, self.errors, self.cpu_s = 0, 0, 0.0

    def _picked(self, key: str) -> bool:
        return int(key.split("i=")[1].split("/")[0]) % self.sample_every == 0

    def run(self):
        from mlflow.tracking import MlflowClient

        client, active, ended = MlflowClient(self.uri), {}, set()
        while not self.stop.is_set():
            started = time.time()
            lg = PROBE.logger  # the run ids come from the writer's own map, not from a search
            for key, run_id in list(lg.by_key.items()) if lg else []:
                if run_id not in ended and run_id not in active and self._picked(key):
                    active[run_id], self.sampled = set(), self.sampled + 1
            for run_id, seen in list(active.items()):
                try:
                    history = client.get_metric_history(run_id, "reported_at")
                except Exception:
                    self.errors += 1
                    continue
                now = time.time()
                for m in history:
                    if m.step not in seen:
                        seen.add(m.step)
                        self.samples.append((PROBE.completed, now - m.value))
                if len(seen) >= self.epochs:
                    ended.add(run_id)
                    del active[run_id]
            if active or ended:
                self.rounds.append(time.time() - started)
            self.stop.wait(self.every_s)
        self.cpu_s = time.thread_time()


# -- the setup ------------------------------------------------------------------
def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(work: Path, port: int) -> subprocess.Popen:
    (work / "artifacts").mkdir()
    log = open(work / "mlflow-server.log", "w")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mlflow",
            "server",
            "--backend-store-uri",
            f"sqlite:///{work / 'mlflow.db'}",
            "--artifacts-destination",
            str(work / "artifacts"),
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    deadline = time.time() + 180
    while time.time() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"mlflow server exited: {(work / 'mlflow-server.log').read_text()[-2000:]}")
        with contextlib.suppress(OSError):
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=2) as r:
                if r.status == 200:
                    return proc
        time.sleep(0.5)
    stop_server(proc)
    raise RuntimeError("mlflow server did not answer /health in 180 s")


def stop_server(proc: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGTERM)  # its own session: the server and its workers
    try:
        proc.wait(20)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def measure(args) -> dict:
    work = Path(tempfile.mkdtemp(prefix="ttsr", dir="/tmp"))
    # Ray's session files and its "current cluster" address go here, not /tmp/ray: a plain
    # ray.init() elsewhere on this machine must not find this cluster.
    os.environ["RAY_TMPDIR"] = str(work)
    server = cluster = None
    try:
        port = free_port()
        server = start_server(work, port)
        import ray
        from ray.cluster_utils import Cluster

        cluster = Cluster(
            initialize_head=True, head_node_args={"num_cpus": args.cpus, "include_dashboard": False, **LOOPBACK}
        )
        for _ in range(args.nodes - 1):
            cluster.add_node(num_cpus=args.cpus, **LOOPBACK)
        ray.init(address=cluster.address, log_to_driver=False, configure_logging=False)
        gcs = ray.get_runtime_context().gcs_address
        if not gcs.startswith("127.0.0.1:"):
            raise RuntimeError(f"Ray bound to {gcs}, not loopback")
        return sweep(args, f"http://127.0.0.1:{port}", work, server.pid)
    finally:
        if cluster is not None:
            import ray

            ray.shutdown()
            cluster.shutdown()
        if server is not None:
            stop_server(server)
        if args.keep:
            print(f"kept {work} (server log, progress log, sqlite store)", file=sys.stderr)
        else:
            shutil.rmtree(work, ignore_errors=True)


def sweep(args, uri: str, work: Path, server_sid: int) -> dict:
    import mlflow
    from mlflow.tracking import MlflowClient

    import tactile_tune.tracking.mlflow_callback as callback
    from tactile_tune.orchestrator import state_folder
    from tactile_tune.orchestrator import sweep as sw
    from tactile_tune.search_spaces.base import SweepPlan, TrialSpec
    from tactile_tune.search_spaces.registry import Prepared
    from tactile_tune.tracking import store, writer
    from tactile_tune.tracking.store import TAG

    mlflow.set_tracking_uri(uri)  # as run_sweep does; the model hook logs through it
    client = MlflowClient(uri)
    name = f"driver-scale-{args.trials}"
    trials = [
        TrialSpec(
            f"scale/idle/i={i}/repeat=0",
            "idle",
            0,
            f"idle {i}",
            {"study": "idle", "value": str(i), "repeat": 0, "seed": i, "epochs": args.epochs, "sleep_s": args.sleep},
        )
        for i in range(args.trials)
    ]
    plan = SweepPlan("driver_scale", "idle", "bench", trials, description="driver scale benchmark")
    exp_id = store.experiment_id(client, plan.space)
    parent_id = client.create_run(
        exp_id,
        run_name=name,
        tags={
            f"{TAG}role": "sweep",
            f"{TAG}sweep": name,
            f"{TAG}data": "none",
            f"{TAG}profile": plan.profile,
            f"{TAG}study": plan.study,
            f"{TAG}space": plan.space,
            f"{TAG}trials": str(plan.total),
        },
    ).info.run_id
    hook = log_checkpoint_and_model if args.log_model else log_checkpoint
    prepared = Prepared(trainable=idle_trial, params={}, data_tag="none", artifact_hook=hook, metric="val_top1")
    opts = sw.RunOptions(name=name, max_concurrent=args.concurrent, cache_dir=work / "cache")
    callback.MlflowSweepLogger = instrumented(callback.MlflowSweepLogger)  # fit_job imports it at call time
    writer.with_retries = timed(writer.with_retries)  # the writer thread looks it up at each write

    sampler = Sampler()
    poller = Poller(uri, args.poll, max(1, args.trials // args.sampled), args.epochs)
    rss0, srv0 = rss(), session_cpu_s(server_sid)
    ru0, wall0 = resource.getrusage(resource.RUSAGE_SELF), time.time()
    sampler.start()
    poller.start()
    if args.tracemalloc:
        tracemalloc.start(8)
        before = tracemalloc.take_snapshot()
    with open(work / "progress.log", "w") as out, contextlib.redirect_stdout(out):
        owner = state_folder.Owner(name, name, plan.space, parent_id, store.redact(uri))
        storage = str(work / "ray_results")
        job = sw.FitJob(plan, prepared, opts, name, storage, uri, exp_id, parent_id, False, _one_unit, owner)
        logger = sw.fit_job(job)
    heap = heap_growth(before, tracemalloc.take_snapshot()) if args.tracemalloc else None
    wall, ru1 = time.time() - wall0, resource.getrusage(resource.RUSAGE_SELF)
    srv1, rss1 = session_cpu_s(server_sid), rss()
    for t in (sampler, poller):
        t.stop.set()
        t.join()
    client.set_terminated(parent_id)
    cpu = (ru1.ru_utime + ru1.ru_stime) - (ru0.ru_utime + ru0.ru_stime) - sampler.cpu_s - poller.cpu_s
    n = args.trials
    lags = [lag for _, lag in poller.samples]
    return {
        "trials": n,
        "nodes": args.nodes,
        "cpus": args.nodes * args.cpus,
        "concurrent": args.concurrent,
        "epochs": args.epochs,
        "sleep_s": args.sleep,
        "log_model": args.log_model,
        "wall_s": wall,
        "ideal_wall_s": math.ceil(n / args.concurrent) * args.epochs * args.sleep,
        "cpu_s": cpu,
        "writer_cpu_s": sum(sampler.writer.values()) / os.sysconf("SC_CLK_TCK"),
        "server_cpu_s": srv1 - srv0,
        "poll_cpu_s": poller.cpu_s,
        "writes": len(PROBE.writes),
        "write_busy_s": sum(s for _, s in PROBE.writes),
        "write_ms": {
            k: 1000 * statistics.median([s for w, s in PROBE.writes if w == k]) for k in {w for w, _ in PROBE.writes}
        },
        "lag": spread(lags),
        "delivery": spread(PROBE.delivery),
        "poll_round_s": statistics.median(poller.rounds) if poller.rounds else None,
        "poll_errors": poller.errors,
        "sampled_trials": poller.sampled,
        "end_lag_s": PROBE.flushed - PROBE.last_report,
        "backlog_at_end": PROBE.backlog,
        "flush_s": PROBE.flushed - PROBE.fit_end,
        "max_backlog": max((r[3] for r in sampler.rows), default=0),
        "rss_start_mb": rss0 / 2**20,
        "rss_end_mb": rss1 / 2**20,
        "rss_peak_mb": max([rss1, *(r[2] for r in sampler.rows)]) / 2**20,
        "maxrss_mb": ru1.ru_maxrss / 1024,
        **growth(sampler.rows, n),
        "by_decile": deciles(poller.samples, sampler.rows, n),
        "write_errors": len(logger.write_errors),
        "repaired": len(PROBE.repaired),
        **({"heap_growth": heap} if heap is not None else {}),
        **verify(client, exp_id, parent_id, n, args.epochs),
    }


def heap_growth(before, after, top: int = 12) -> list[dict]:
    """Where the driver's Python heap grew over the sweep, by file (tracemalloc)."""
    stats = after.compare_to(before, "filename")
    return [
        {
            "file": str(st.traceback[0].filename).split("site-packages/")[-1],
            "kb": st.size_diff / 1024,
            "blocks": st.count_diff,
        }
        for st in stats[:top]
    ]


def spread(values: list[float]) -> dict:
    if not values:
        return {"n": 0, "median": None, "p95": None, "max": None}
    p95 = statistics.quantiles(values, n=20)[-1] if len(values) > 1 else values[0]
    return {"n": len(values), "median": statistics.median(values), "p95": p95, "max": max(values)}


def growth(rows: list, n: int) -> dict:
    """RSS against finished trials, from 10 % of them on: the slope (KB per trial) and its R^2."""
    pts = [(done, mem) for _, done, mem, _ in rows if done >= 0.1 * n]
    if len({d for d, _ in pts}) < 3:
        return {"rss_kb_per_trial": None, "rss_r2": None}
    x, y = zip(*pts)
    fit = statistics.linear_regression(x, y)
    r2 = statistics.correlation(x, y) ** 2 if len(set(y)) > 1 else 0.0
    return {"rss_kb_per_trial": fit.slope / 1024, "rss_r2": r2}


def deciles(samples: list, rows: list, n: int) -> list[dict]:
    """Lag, queue and RSS over each tenth of the finished trials: where they start to grow."""
    out = []
    for d in range(10):
        lo, hi = d * n / 10, (d + 1) * n / 10
        lags = [lag for done, lag in samples if lo <= done < hi or (d == 9 and done >= n)]
        part = [r for r in rows if lo <= r[1] < hi or (d == 9 and r[1] >= n)]
        out.append(
            {
                "finished": f"{int(lo)}-{int(hi)}",
                "lag_median": statistics.median(lags) if lags else None,
                "lag_max": max(lags, default=None),
                "queue_max": max((r[3] for r in part), default=None),
                "rss_mb": part[-1][2] / 2**20 if part else None,
            }
        )
    return out


def verify(client, exp_id: str, parent_id: str, n: int, epochs: int) -> dict:
    """One child run per trial key, finished, each history holding epochs 1..E exactly once."""
    from tactile_tune.tracking import store
    from tactile_tune.tracking.store import TAG

    runs = store.children(client, exp_id, parent_id)
    want = list(range(1, epochs + 1))

    def exact(run) -> bool:
        return all(sorted(m.step for m in client.get_metric_history(run.info.run_id, k)) == want for k in HISTORIES)

    with ThreadPoolExecutor(4) as pool:
        ok = sum(pool.map(exact, runs))
    tags = [r.data.tags for r in runs]
    keys = {t.get(f"{TAG}trial_key") for t in tags}
    finished = sum(r.info.status == store.FINISHED and r.data.tags.get(f"{TAG}outcome") == "completed" for r in runs)
    return {
        "child_runs": len(runs),
        "unique_keys": len(keys),
        "finished": finished,
        "histories_ok": ok,
        "artifacts_logged": sum(t.get(f"{TAG}artifacts") == "logged" for t in tags),
        "nodes_used": len({t.get(f"{TAG}node") for t in tags} - {None}),
        "problems": abs(len(runs) - n) + (len(runs) - len(keys)) + (n - finished) + (n - ok),
    }


# -- the report -----------------------------------------------------------------
def _f(v, fmt="{:.2f}") -> str:
    return "n/a" if v is None else fmt.format(v)


ROWS = [
    ("virtual nodes x CPUs", lambda r: f"{r['nodes']} x {r['cpus'] // r['nodes']} = {r['cpus']}"),
    ("concurrent trials (max)", lambda r: str(r["concurrent"])),
    ("epochs x sleep per trial", lambda r: f"{r['epochs']} x {r['sleep_s']:g} s"),
    ("model logged per trial", lambda r: "yes" if r["log_model"] else "no (checkpoint file only)"),
    ("wall s (ideal: waves x epochs x sleep)", lambda r: f"{r['wall_s']:.1f} ({r['ideal_wall_s']:.1f})"),
    ("wall s / trial", lambda r: f"{r['wall_s'] / r['trials']:.3f}"),
    ("driver CPU s / trial", lambda r: f"{r['cpu_s'] / r['trials']:.3f}"),
    ("  of it the writer thread", lambda r: f"{r['writer_cpu_s'] / r['trials']:.3f}"),
    (
        "writer: writes; s spent writing (of the wall)",
        lambda r: f"{r['writes']}; {r['write_busy_s']:.1f} ({r['wall_s']:.1f})",
    ),
    ("writer: median ms per write", lambda r: ", ".join(f"{k} {v:.0f}" for k, v in sorted(r["write_ms"].items()))),
    ("mlflow server CPU s / trial (with the poller's reads)", lambda r: f"{r['server_cpu_s'] / r['trials']:.3f}"),
    (
        "report -> driver callback s (median / p95 / max)",
        lambda r: " / ".join(_f(r["delivery"][k]) for k in ("median", "p95", "max")),
    ),
    (
        "report -> readable in MLflow s (median / p95 / max)",
        lambda r: " / ".join(_f(r["lag"][k]) for k in ("median", "p95", "max")),
    ),
    (
        "  sampled trials; lag samples; poll round s",
        lambda r: f"{r['sampled_trials']}; {r['lag']['n']}; {_f(r['poll_round_s'], '{:.3f}')}",
    ),
    (
        "writer queue: max; at Tune's end (drained in s)",
        lambda r: f"{r['max_backlog']}; {r['backlog_at_end']} ({r['flush_s']:.1f})",
    ),
    ("end lag s (last report -> last write)", lambda r: f"{r['end_lag_s']:.2f}"),
    (
        "driver RSS MB: start / end / peak",
        lambda r: f"{r['rss_start_mb']:.0f} / {r['rss_end_mb']:.0f} / {r['rss_peak_mb']:.0f}",
    ),
    ("RSS growth KB / finished trial (R^2)", lambda r: f"{_f(r['rss_kb_per_trial'], '{:.1f}')} ({_f(r['rss_r2'])})"),
    ("child runs / unique keys / completed", lambda r: f"{r['child_runs']} / {r['unique_keys']} / {r['finished']}"),
    ("runs with each epoch exactly once", lambda r: f"{r['histories_ok']} of {r['trials']}"),
    ("artifacts logged; nodes used", lambda r: f"{r['artifacts_logged']}; {r['nodes_used']}"),
    ("write errors; repaired by reconcile", lambda r: f"{r['write_errors']}; {r['repaired']}"),
]


def table(results: list[dict]) -> str:
    head = "| | " + " | ".join(f"{r['trials']} trials" for r in results) + " |"
    lines = [head, "|---" * (len(results) + 1) + "|"]
    lines += [f"| {label} | " + " | ".join(fn(r) for r in results) + " |" for label, fn in ROWS]
    return "\n".join(lines)


def decile_table(r: dict) -> str:
    lines = [
        f"{r['trials']} trials, by tenth of finished trials:",
        "",
        "| finished | lag median s | lag max s | writer queue max | RSS MB |",
        "|---|---|---|---|---|",
    ]
    lines += [
        f"| {d['finished']} | {_f(d['lag_median'])} | {_f(d['lag_max'])} | "
        f"{_f(d['queue_max'], '{}')} | {_f(d['rss_mb'], '{:.0f}')} |"
        for d in r["by_decile"]
    ]
    return "\n".join(lines)


def goals(results: list[dict]) -> None:
    for r in results:
        n = r["trials"]
        check(f"end lag s at {n} trials", r["end_lag_s"], "<", 5.0)
        check(f"trials lost or duplicated at {n}", r["problems"], "<=", 0)
        if r["rss_kb_per_trial"] is not None:
            check(f"driver RSS growth KB per finished trial at {n}", r["rss_kb_per_trial"], "<", 10.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--nodes", type=int, default=4, help="virtual Ray nodes, the head included")
    ap.add_argument("--cpus", type=int, default=8, help="logical CPUs per virtual node")
    ap.add_argument("--concurrent", type=int, default=32, help="max_concurrent_trials")
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--sleep", type=float, default=0.1, help="seconds between a trial's reports")
    ap.add_argument("--poll", type=float, default=0.25, help="seconds between the lag poller's rounds")
    ap.add_argument("--sampled", type=int, default=50, help="trials whose lag the poller follows")
    ap.add_argument("--log-model", action="store_true", help="log a tiny torch model per trial too")
    ap.add_argument(
        "--tracemalloc", action="store_true", help="also trace the driver's Python heap and say where it grew (slower)"
    )
    ap.add_argument("--json", type=Path, help="save the results here")
    ap.add_argument("--keep", action="store_true", help="keep the temp folder (logs, sqlite store)")
    ap.add_argument("--table", type=Path, nargs="+", help="print the table of saved results and stop")
    args = ap.parse_args()
    if args.table:
        results = [json.loads(p.read_text()) for p in args.table]
    else:
        results = [measure(args)]
        if args.json:
            args.json.write_text(json.dumps(results[0], indent=1))
    print(table(results))
    for r in results:
        print()
        print(decile_table(r))
    print()
    goals(results)
    verdict()


if __name__ == "__main__":
    main()
