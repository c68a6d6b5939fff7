"""Rescore saved glove models in the other precision: does bf16 cost accuracy in scoring or in training?

Question: is what bf16 changes in a glove trial's accuracy made in its evaluation (precise BN and
scoring in bf16) or in its trained weights?

Answer (2026-12-24, 2-core AMD EPYC, avx512_bf16, no AMX; the 22 N = 3 bf16 trials of a seed-0
quick record): in the weights.  Rescored in fp32, test top-1 moves +0.01 [-0.05, +0.07] points;
with precise BN in fp32 +0.01 [-0.09, +0.11]; with both -0.00 [-0.12, +0.11]; the rebuilt networks
give back each recorded test top-1.  Scoring stays in the training precision (docs/benchmarks.md).

A glove trial re-estimates its BatchNorm statistics (precise BN) and scores its test set in its
training precision (``trainables/glove.py``): under bf16 autocast for a bf16 trial.  This
script takes the finished trials of a sweep with N > 1 (``--min-frames``), rebuilds each
network from its logged model's weights, and scores its test set four ways, with P the
precision it trained in and Q the other one:

- ``as trained``: in P with the logged BN statistics, as the trial did (its recorded
  ``test_top1`` must come back, the check that the rebuild is faithful);
- ``score in Q``: in Q, the logged (P-estimated) BN statistics;
- ``BN in Q``: precise BN redone in Q on the trial's own 256 samples, then scoring in P;
- ``BN and score in Q``: the whole evaluation in Q.

For a bf16 trial, Q = fp32: if the fp32 rescoring recovers the shift a bf16 sweep shows against
an fp32 one, the shift is in the evaluation; if not, it is in the trained weights.  For an fp32
trial, Q = bf16: the shift that bf16 evaluation alone puts on fp32 weights.  Each way is paired
with ``as trained`` over the trials (the same weights, the same samples); the mean paired
difference gets a Student t 95% interval (``scipy.stats.t``).  No training.

On a CPU without native bf16 the bf16 passes are emulated and slow (docs/benchmarks.md):
``--per-class K`` scores K test anchors a class (random frames only) instead of all of them.

    python studies/rescore_precision.py --store /tmp/seedruns/s0 [--sweep NAME] [--per-class 10]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import mlflow
import numpy as np
import scipy.stats
import torch
from mlflow.tracking import MlflowClient

from tactile_tune.checkpoints import build_model
from tactile_tune.configs import GloveTrial
from tactile_tune.data.glove_synth import synthetic_dataset
from tactile_tune.data.stag import TEST, TRAIN, VAL, partition
from tactile_tune.frames import FramePools
from tactile_tune.glove_bundle import GloveBundle, prepare_bundle
from tactile_tune.runtime import autocast, native_bf16
from tactile_tune.search_spaces.glove_profiles import PROFILES
from tactile_tune.trainables.glove import CHANNELS_LAST_ON_CPU, evaluate, precise_bn

CPU = torch.device("cpu")
TAG = "tactile_tune."
PARTS = {"train": TRAIN, "val": VAL, "test": TEST}
WAYS = ("as trained", "score in Q", "BN in Q", "BN and score in Q")


def _sweep(client: MlflowClient, name: str | None):
    exp = client.get_experiment_by_name("glove_grid")
    where = f"tags.`{TAG}role` = 'sweep'" + (f" and tags.`{TAG}sweep` = '{name}'" if name else "")
    sweeps = client.search_runs([exp.experiment_id], where, order_by=["attributes.start_time DESC"], max_results=1)
    if not sweeps:
        raise SystemExit(f"no glove_grid sweep{' ' + repr(name) if name else ''} in the store")
    return exp.experiment_id, sweeps[0]


def _trials(client: MlflowClient, exp_id: str, parent_id: str, min_frames: int) -> list:
    runs = client.search_runs(
        [exp_id],
        f"tags.`mlflow.parentRunId` = '{parent_id}' and tags.`{TAG}role` = 'trial' and attributes.status = 'FINISHED'",
        max_results=1000,
    )
    return sorted(
        (r for r in runs if int(r.data.params.get("n_frames", 1)) >= min_frames), key=lambda r: r.info.run_name
    )


def _weights(client: MlflowClient, run) -> dict:
    """The logged model's weights and buffers, by the network's own names."""
    models = client.search_logged_models(
        experiment_ids=[run.info.experiment_id], filter_string=f"source_run_id = '{run.info.run_id}'"
    )
    if not models:
        raise SystemExit(f"run {run.info.run_name} has no logged model")
    return mlflow.pytorch.load_model(models[0].model_uri).state_dict()


def _score(model, bundle, x, cfg, precision: str, cluster: bool) -> dict:
    with autocast(CPU, precision):
        m = evaluate(model, bundle, x, cfg, CPU, keep_confusion=False, parts=("test",), cluster=cluster)
    return {k: 100.0 * v for k, v in m.items() if k in ("test_top1", "test_cluster_top1")}


def rescore(run, state: dict, bundle, x, cluster: bool) -> dict:
    """The four scorings of one trial, in % (see the module docstring)."""
    cfg = GloveTrial.from_wire(json.loads(run.data.tags[f"{TAG}config"]))
    trained = run.data.tags.get(f"{TAG}precision", "fp32")
    other = "fp32" if trained == "bf16" else "bf16"
    out = {"trained": trained}
    for redo in (False, True):
        model = build_model(cfg, bundle.n_classes)
        if cfg.arch in CHANNELS_LAST_ON_CPU.get(trained, ()):
            model = model.to(memory_format=torch.channels_last)  # as the trial ran
        model.load_state_dict(state)
        if redo:  # the trial's own draw of 256 training samples, at its last epoch, in Q
            with autocast(CPU, other):
                precise_bn(model, bundle, x, cfg, cfg.epochs - 1, CPU)
        for precision in (trained, other):
            way = {(False, trained): "as trained", (False, other): "score in Q"}.get((redo, precision))
            way = way or ("BN in Q" if precision == trained else "BN and score in Q")
            out[way] = _score(model, bundle, x, cfg, precision, cluster)
    return out


def _bundle(ds, options: dict, profile, n_values: list[int], cache: Path, per_class: int | None) -> GloveBundle:
    """The sweep's bundle (``glove_space.prepare``'s); with ``per_class``, K test anchors a class
    and no K-means selections (a cluster fit per subset would cost more than the scoring)."""
    if per_class is None:
        return prepare_bundle(ds, options["split"], set(n_values), 0, profile.eval_per_class, cache)
    part = partition(ds, options["split"], seed=0)
    pools = {name: FramePools.build(ds.recording, ds.valid, ds.balanced, part, which) for name, which in PARTS.items()}
    pools["test"] = pools["test"].subsample(per_class, ds.y, 0)
    return GloveBundle(ds.x, ds.y, ds.classes, pools, {}, {})


def paired(diffs: list[float]) -> tuple[float, float, float]:
    """(mean, 95% CI low, high) of paired differences, Student t with n - 1 degrees of freedom."""
    d = np.asarray(diffs, float)
    if len(d) < 2 or np.all(d == d[0]):
        return float(d.mean()), float(d.mean()), float(d.mean())
    low, high = scipy.stats.t.interval(0.95, len(d) - 1, loc=d.mean(), scale=scipy.stats.sem(d))
    return float(d.mean()), float(low), float(high)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--store", default=".", help="the folder of the sweep's mlflow.db")
    ap.add_argument("--cache", default=None, help="its data cache (default: STORE/.tactile_tune); only read")
    ap.add_argument("--sweep", default=None, help="the sweep's name (default: the newest glove_grid sweep)")
    ap.add_argument("--min-frames", type=int, default=2)
    ap.add_argument("--per-class", type=int, default=None, help="score K test anchors a class, random frames only")
    ap.add_argument("--max-trials", type=int, default=None)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    store = Path(a.store).resolve()
    uri = f"sqlite:///{store / 'mlflow.db'}"
    mlflow.set_tracking_uri(uri)  # models:/ URIs resolve through it
    client = MlflowClient(uri)
    exp_id, sweep = _sweep(client, a.sweep)
    options = json.loads(sweep.data.tags[f"{TAG}options"])
    profile = PROFILES[sweep.data.tags[f"{TAG}profile"]]
    if sweep.data.tags.get(f"{TAG}data", "synthetic") != "synthetic":
        raise SystemExit("only sweeps on the synthetic data are rescored (the file is not recorded here)")
    trials = _trials(client, exp_id, sweep.info.run_id, a.min_frames)[: a.max_trials]
    if not trials:
        raise SystemExit(f"no finished trial with N >= {a.min_frames} in sweep {sweep.info.run_name}")
    cache = Path(a.cache) if a.cache else store / ".tactile_tune"
    ds = synthetic_dataset(
        cache / "data", profile=profile.synth_size, seed=0, normalization=options.get("normalization", "stag")
    )
    n_values = sorted({int(r.data.params["n_frames"]) for r in trials})
    bundle = _bundle(ds, options, profile, n_values, cache, a.per_class)
    x = torch.from_numpy(bundle.x)
    cluster = a.per_class is None
    metrics = ("test_top1", "test_cluster_top1") if cluster else ("test_top1",)
    print(
        f"sweep {sweep.info.run_name}: {len(trials)} finished trials with N in {n_values}; "
        f"{len(bundle.pools['test'].anchors)} test anchors; torch {torch.__version__}, {a.threads} thread(s), "
        f"native bf16: {native_bf16(CPU)}"
    )
    rows = []
    for run in trials:
        t0 = time.perf_counter()
        r = rescore(run, _weights(client, run), bundle, x, cluster)
        r["recorded"] = {k: 100.0 * run.data.metrics[k] for k in metrics}
        r["name"], r["n"] = run.info.run_name, int(run.data.params["n_frames"])
        rows.append(r)
        print(
            f"{r['name']} (N = {r['n']}, trained {r['trained']}, {time.perf_counter() - t0:.0f} s): test top-1 "
            f"recorded {r['recorded']['test_top1']:.2f}, " + ", ".join(f"{w} {r[w]['test_top1']:.2f}" for w in WAYS),
            flush=True,
        )
    if cluster:
        same = sum(abs(r["as trained"][m] - r["recorded"][m]) < 1e-6 for r in rows for m in metrics)
        print(f"the rebuilt networks reproduce {same} of {len(metrics) * len(rows)} recorded test metrics exactly")
    print("| trained in | metric | N | trials | as trained, mean % | way | paired difference, points (95% CI) |")
    print("|---|---|---|---|---|---|---|")
    for trained in ("bf16", "fp32"):
        for m in metrics:
            for n in [*n_values, "all"] if len(n_values) > 1 else n_values:
                group = [r for r in rows if r["trained"] == trained and (n == "all" or r["n"] == n)]
                if not group:
                    continue
                base = np.mean([r["as trained"][m] for r in group])
                for w in WAYS[1:]:
                    mean, low, high = paired([r[w][m] - r["as trained"][m] for r in group])
                    print(
                        f"| {trained} | {m} | {n} | {len(group)} | {base:.2f} | {w} | "
                        f"{mean:+.2f} [{low:+.2f}, {high:+.2f}] |"
                    )


if __name__ == "__main__":
    main()
