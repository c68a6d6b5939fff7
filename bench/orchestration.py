"""Orchestration overhead: tactile-tune against what a user would otherwise write.

Three ways to run the same glove_grid trials (the same plan, trainable code and
cached data), each in a fresh process, timed from the outside:

* ``tactile-tune``: ``tactile-tune run glove_grid --profile P --study S``;
* ``hand-written``: a minimal Ray Tune script over the same ``train_glove``
  trainable with Ray's ``MLflowLoggerCallback``, at the same concurrency (the
  script is :func:`handwritten`, below);
* ``plain``: the trials back to back in one Python process, no Ray, no MLflow,
  with torch on every core (the trainable's own epoch, precise-BN, evaluation
  and checkpoint code, called in a loop).

Reports the wall ratios and the sweep efficiency of the two Ray runs: useful
training seconds (the sum of the trials' own ``time_total_s``, from Ray's
``result.json``) over wall seconds x cores.  It also splits the rest of
tactile-tune's wall time, from the stored records (:func:`fixed_costs`).

    python bench/orchestration.py [--profile quick] [--study all] [--concurrent 2]

Targets (issue 7): tactile-tune no slower than the hand-written script;
efficiency >= 0.85 on the quick profile; per-trial fixed cost under 1 s.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from targets import check, verdict

ENV = {"MLFLOW_DISABLE_TELEMETRY": "true", "RAY_USAGE_STATS_ENABLED": "0", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}


def _plan_and_bundle(study: str, profile: str, cache: Path):
    from tactile_tune.orchestrator import glove_space
    from tactile_tune.search_spaces import glove_grid

    plan = glove_grid.plan(study, profile, {}, 1)
    return plan, glove_space.prepare(plan, None, cache).params["bundle"]


def handwritten(study: str, profile: str, concurrent: int, work: Path) -> None:
    """The minimal Ray Tune script a user would write around the same trainable."""
    from ray import tune
    from ray.air.integrations.mlflow import MLflowLoggerCallback

    from tactile_tune.trainables.glove import train_glove

    plan, bundle = _plan_and_bundle(study, profile, work / ".tactile_tune")
    trainable = tune.with_resources(tune.with_parameters(train_glove, bundle=bundle), {"cpu": 1})
    grid = [{**t.config, "key": t.key, "run_name": t.run_name} for t in plan.trials]
    tune.Tuner(
        trainable,
        param_space={"trial": tune.grid_search(grid)},
        tune_config=tune.TuneConfig(max_concurrent_trials=concurrent),
        run_config=tune.RunConfig(
            name="handwritten",
            storage_path=str(work / "ray_results"),
            verbose=0,
            checkpoint_config=tune.CheckpointConfig(num_to_keep=1),
            callbacks=[
                MLflowLoggerCallback(
                    tracking_uri=f"sqlite:///{work}/hand.db", experiment_name="handwritten", save_artifact=False
                )
            ],
        ),
    ).fit()


def plain(study: str, profile: str, work: Path) -> None:
    """The same trials back to back in this process: no Ray, no MLflow, torch on every core."""
    import torch

    from tactile_tune.checkpoints import build_model
    from tactile_tune.trainables.glove import evaluate, lr_factor, precise_bn, train_epoch

    torch.set_num_threads(os.cpu_count() or 1)
    plan, bundle = _plan_and_bundle(study, profile, work / ".tactile_tune")
    x = torch.from_numpy(bundle.x)
    from tactile_tune.configs import GloveTrial
    from tactile_tune.runtime import autocast
    from tactile_tune.trainables.glove import CHANNELS_LAST_ON_CPU, EVAL_PARTS, glove_precision

    scaler = torch.amp.GradScaler("cuda", enabled=False)
    cpu = torch.device("cpu")
    for t in plan.trials:
        cfg = GloveTrial.from_wire(t.wire())
        precision = glove_precision(cfg, cpu)  # as the trainable resolves it
        torch.manual_seed(cfg.seed)
        model = build_model(cfg, bundle.n_classes)
        if cfg.arch in CHANNELS_LAST_ON_CPU.get(precision, ()):
            model = model.to(memory_format=torch.channels_last)
        opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, fused=True)
        sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda e, p=cfg.lr_period: lr_factor(e, p))
        for epoch in range(cfg.epochs):
            train_epoch(model, opt, scaler, bundle, x, cfg, epoch, cpu, precision)
            sched.step()
            full = epoch + 1 == cfg.epochs or epoch + 1 in cfg.read_at
            with autocast(cpu, precision):
                precise_bn(model, bundle, x, cfg, epoch, cpu)
                evaluate(
                    model,
                    bundle,
                    x,
                    cfg,
                    cpu,
                    keep_confusion=epoch + 1 == cfg.epochs,
                    parts=EVAL_PARTS if full else ("val",),
                    cluster=full,
                )
            torch.save({"model": model.state_dict(), "optim": opt.state_dict()}, work / "state.pt")


def _results(root: Path) -> list[list[dict]]:
    """Every trial's reports, from Ray Tune's result.json files."""
    out = []
    for f in sorted(root.rglob("result.json")):
        rows = [json.loads(line) for line in f.read_text().splitlines() if line.strip()]
        if rows:
            out.append(rows)
    return out


def fixed_costs(work: Path, trials: list[list[dict]], began: float, ended: float, slots: int) -> dict[str, float]:
    """Where tactile-tune's wall time goes outside the trials' own clocks.

    * startup: the process starts -> the first trial's clock starts (imports, data,
      Ray, the MLflow parent run);
    * teardown: the last trial's last report -> the process ends (the last records,
      the report, Ray's shutdown);
    * per-trial gap: slot-seconds between the first and the last report that no
      trial's clock covers, per trial (scheduling, the actor's reset, the trainable's
      set-up before its clock; the tail, when fewer trials than slots are left, counts
      too, so this is an upper bound);
    * record latency: a trial's last report -> its MLflow child run ends (metrics,
      model and artifacts, written on the callback's thread while other trials train).
    """
    import mlflow

    first = min(rows[0]["timestamp"] - rows[0]["time_this_iter_s"] for rows in trials)
    last = max(rows[-1]["timestamp"] for rows in trials)
    busy = sum(rows[-1]["time_total_s"] for rows in trials)
    client = mlflow.MlflowClient(f"sqlite:///{work}/mlflow.db")
    exp = client.get_experiment_by_name("glove_grid")
    ends = {
        r.data.tags.get("tactile_tune.trial_key"): r.info.end_time
        for r in client.search_runs([exp.experiment_id])
        if r.info.end_time
    }
    latency = [
        ends[rows[0]["config"]["trial"]["key"]] / 1000 - rows[-1]["timestamp"]
        for rows in trials
        if rows[0]["config"]["trial"]["key"] in ends
    ]
    return {
        "startup_s": first - began,
        "teardown_s": ended - last,
        "per_trial_gap_s": (slots * (last - first) - busy) / len(trials),
        "record_latency_s": statistics.median(latency),
        "first_epoch_s": statistics.median(rows[0]["time_this_iter_s"] for rows in trials),
    }


def _timed(cmd: list[str], cwd: Path, clock: dict | None = None) -> float:
    began = time.time()
    t = time.perf_counter()
    subprocess.run(
        cmd, cwd=cwd, env={**os.environ, **ENV}, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    if clock is not None:
        clock.update(began=began, ended=time.time())
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--profile", default="quick")
    ap.add_argument("--study", default="all")
    ap.add_argument("--concurrent", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--side", choices=["handwritten", "plain"], help=argparse.SUPPRESS)
    ap.add_argument("--work", type=Path, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.side == "handwritten":
        return handwritten(a.study, a.profile, a.concurrent, a.work)
    if a.side == "plain":
        return plain(a.study, a.profile, a.work)

    cores = os.cpu_count() or 1
    me = [sys.executable, str(Path(__file__).resolve())]
    common = ["--profile", a.profile, "--study", a.study, "--concurrent", str(a.concurrent)]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        _plan_and_bundle(a.study, a.profile, work / ".tactile_tune")  # data and K-means cached for all three
        clock: dict = {}
        walls = {
            "tactile-tune": _timed(
                [
                    str(Path(sys.executable).with_name("tactile-tune")),
                    "run",
                    "glove_grid",
                    "--profile",
                    a.profile,
                    "--study",
                    a.study,
                    "--name",
                    "bench",
                    "--max-concurrent",
                    str(a.concurrent),
                ],
                work,
                clock,
            ),
            "hand-written": _timed([*me, *common, "--side", "handwritten", "--work", str(work)], work),
            "plain": _timed([*me, *common, "--side", "plain", "--work", str(work)], work),
        }
        ours, hand = _results(work / "ray_results" / "bench"), _results(work / "ray_results" / "handwritten")
        useful = {
            k: sum(rows[-1]["time_total_s"] for rows in v) for k, v in (("tactile-tune", ours), ("hand-written", hand))
        }
        fixed = fixed_costs(work, ours, clock["began"], clock["ended"], a.concurrent)
    print(f"{a.profile} profile, study {a.study}, {len(ours)} trials, {a.concurrent} concurrent, {cores} cores")
    print("| run | wall s | vs hand-written | useful trial s | efficiency |")
    print("|---|---|---|---|---|")
    for k, w in walls.items():
        eff = f"{useful[k] / (w * cores):.2f}" if k in useful else ""
        u = f"{useful[k]:.0f}" if k in useful else ""
        print(f"| {k} | {w:.0f} | {w / walls['hand-written']:.3f}x | {u} | {eff} |")
    print("tactile-tune outside the trials' clocks: " + ", ".join(f"{k} {v:.2f}" for k, v in fixed.items()))
    check("tactile-tune / hand-written wall", walls["tactile-tune"] / walls["hand-written"], "<=", 1.0)
    check("tactile-tune sweep efficiency", useful["tactile-tune"] / (walls["tactile-tune"] * cores), ">=", 0.85)
    check("per-trial gap at steady state, s", fixed["per_trial_gap_s"], "<", 1.0)
    verdict()


if __name__ == "__main__":
    main()
