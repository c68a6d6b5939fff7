"""The single MLflow writer of a sweep: a Ray Tune callback on the driver.

Trials never talk to MLflow themselves.  Every write goes through this
callback on the driver, so concurrent trials cannot interleave or lose writes,
whatever the store (sqlite included).  Run creation happens inline (it is
fast and the run id is needed at once); everything else, per-epoch metrics and
the slow artifact and model logging (seconds per model), goes through one
writer thread in order (``tracking/writer.py``), so the Tune loop never waits on MLflow.

It is idempotent by trial key: on a resumed sweep it finds the child run a key
already has and reuses it, and it logs an epoch's metrics only if that step is
not in the run yet.  So after any number of interruptions each trial has one
child run and each epoch's metrics are recorded exactly once.

MLflow 3's logged models: each child run gets its logged model when the run is
created (``create_logged_model``, status PENDING, with the trial's params and
tags), so every epoch's metrics are linked to it (``model_id``) as they arrive;
the artifact hook then logs the trained network into that same model at the
end, which makes it READY (or FAILED, for a crashed trial).  The hook's
``datasets`` (``tracking/datasets.py``) are logged as the run's inputs, and each
metric names the dataset it was computed on by its prefix (``train_``,
``val_``, ``test_``).  The trainable's ``sys_*`` numbers (its process's CPU and
memory) become MLflow's ``system/*`` metrics, linked to neither.
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path

from mlflow.entities import LoggedModelStatus, Metric, Param, RunTag
from mlflow.tracking import MlflowClient
from ray.tune import Callback

from tactile_tune.tracking import datasets as data_inputs
from tactile_tune.tracking.store import FAILED, FINISHED, KILLED, TAG, children, linked, without_credentials
from tactile_tune.tracking.writer import BatchingWriter
from tactile_tune.trials import TrialConfig, complete_spec, trial_spec

# What Ray Tune adds to every result; the rest is the trainable's own metrics.
_RAY_KEYS = {
    "timestamp",
    "checkpoint_dir_name",
    "done",
    "training_iteration",
    "trial_id",
    "date",
    "time_this_iter_s",
    "time_total_s",
    "pid",
    "hostname",
    "node_ip",
    "time_since_restore",
    "iterations_since_restore",
    "should_checkpoint",
    "epoch",
}
# (client, run id, trial config, checkpoint folder, logged model id) -> None
ArtifactHook = Callable[[MlflowClient, str, dict, Path, str | None], None]
MODEL_TAG = f"{TAG}model_id"  # the child run's logged model, found again on a resume


class MlflowSweepLogger(Callback):
    def __init__(
        self,
        tracking_uri: str,
        experiment_id: str,
        parent_id: str,
        run_tags: dict[str, str],
        artifact_hook: ArtifactHook | None = None,
    ):
        self.uri, self.exp_id, self.parent_id = tracking_uri, experiment_id, parent_id
        self.run_tags = run_tags
        self.hook = artifact_hook
        self.client = MlflowClient(tracking_uri)
        self.by_key: dict[str, str] = {}  # trial key -> child run id
        self.model_of: dict[str, str] = {}  # child run id -> its logged model id
        self.datasets = tuple(getattr(artifact_hook, "datasets", ()) or ())
        self.last_step: dict[str, int] = {}  # run id -> last epoch recorded
        self.run_of: dict[str, str] = {}  # Ray trial id -> run id
        self.checkpoints: dict[str, object] = {}
        self.finished: set[str] = set()
        self.failed: dict[str, str] = {}
        self.diverged: set[str] = set()
        self.write_errors: list[str] = []
        self.interrupted = False  # set by the driver: Ray Tune stopped on Ctrl-C
        self.writer = BatchingWriter(self.client, self._write_failed)
        self.disk = None  # the driver's disk_full.Watch, while Tuner.fit runs
        self.terminated: set[str] = set()  # keys Ray Tune holds as finished, at the end
        # Trials this session saw start and saw complete: one started and never completed was
        # stopped by the experiment's end (Ctrl-C), even though Ray then calls it TERMINATED.
        self._started: set[str] = set()
        self._completed: set[str] = set()
        self._created: set[str] = set()  # child runs this session created
        self._open: dict[str, str] = {}  # Ray trial id -> the run this session created or reopened
        self._logged: set[str] = set()  # child runs whose artifacts this session logged

    def __getstate__(self):
        # Ray Tune pickles its callbacks into the experiment state (tuner.pkl): keep only the
        # settings, and no credentials. That copy never writes: a resume binds a new logger
        # with the store as its own command gives it (sweep.py, fit_job).
        state = {k: getattr(self, k) for k in ("exp_id", "parent_id", "run_tags", "hook")}
        return {**state, "uri": without_credentials(self.uri)}

    def __setstate__(self, state):
        self.__init__(state["uri"], state["exp_id"], state["parent_id"], state["run_tags"], state["hook"])

    # -- the writer thread (tracking/writer.py) ----------------------------------
    def _submit(self, fn, *args) -> None:
        self.writer.submit(fn, *args)

    @property
    def down(self) -> bool:
        """The store failed a write after all retries: each write is tried once, not 5 times."""
        return self.writer.down

    @down.setter
    def down(self, value: bool) -> None:
        self.writer.down = value

    def _write_failed(self, what, e: Exception) -> None:
        if self.disk is not None and self.disk.report(e):  # the sweep stops, and says so once
            self.down = True
            return
        if not self.down:
            print(
                f"warning: MLflow write failed, results stay in Ray Tune's state: {str(e).splitlines()[0][:200]}",
                file=sys.stderr,
                flush=True,
            )
        self.down = True
        self.write_errors.append(f"{getattr(what, '__name__', what)}: {str(e).splitlines()[0][:300]}")

    def flush(self) -> None:
        """Wait until every queued write is in the store."""
        self.writer.flush()

    def on_experiment_end(self, trials, **info) -> None:
        cut = self._started - self._completed
        self.terminated = {trial_spec(t)["key"] for t in trials if t.status == "TERMINATED" and t.trial_id not in cut}
        # The runs this session opened for trials the experiment's end stopped (Ctrl-C, SIGTERM,
        # a full disk) are closed by the writer that opened them, after their queued epochs:
        # none is left RUNNING, whatever the driver does next.
        for run_id in self._open.values():
            self._submit(self.client.set_terminated, run_id, KILLED)
        self._open.clear()
        self.flush()

    def _last_step(self, run_id: str) -> int:
        # epoch_seconds goes with every recorded step (train_loss is missing where it was NaN).
        hist = self.client.get_metric_history(run_id, "epoch_seconds")
        return max((m.step for m in hist), default=0)

    def setup(self, **info) -> None:
        for run in children(self.client, self.exp_id, self.parent_id):
            key = run.data.tags.get(f"{TAG}trial_key")
            if key is None:
                continue
            self.by_key[key] = run.info.run_id
            self.last_step[run.info.run_id] = self._last_step(run.info.run_id)
            if MODEL_TAG in run.data.tags:
                self.model_of[run.info.run_id] = run.data.tags[MODEL_TAG]
            if run.info.status == FINISHED:
                self.finished.add(key)

    # -- trial lifecycle ------------------------------------------------------
    def on_trial_start(self, iteration, trials, trial, **info) -> None:
        self._started.add(trial.trial_id)
        spec = trial_spec(trial)
        if spec["key"] in self.finished:  # recorded before an interruption: leave it be
            self.run_of[trial.trial_id] = self.by_key[spec["key"]]
            return
        resumed = spec["key"] in self.by_key
        try:
            self.run_of[trial.trial_id] = run_id = self._ensure_run(spec, trial.trial_id)
        except Exception as e:  # the store is away: the trial runs, resume records it
            self.run_of[trial.trial_id] = None
            self._write_failed("create_run", e)
            return
        self._open[trial.trial_id] = run_id
        if resumed:
            # The driver may have died with this trial's last epochs reported to Ray but
            # still queued for MLflow; Ray restores the trial past them, so they never
            # come again.  Write them from Ray's record of the trial first.
            for row in ray_results(trial):
                batch = self._batch(run_id, spec, row)
                if batch is not None:
                    self._submit(self.client.log_batch, *batch)

    def _ensure_run(self, spec: dict, trial_id: str) -> str:
        """The child run of this trial key: created once, reused (marked running) after."""
        run_id = self.by_key.get(spec["key"])
        if run_id is None:
            tags = {
                "mlflow.parentRunId": self.parent_id,
                f"{TAG}role": "trial",
                f"{TAG}trial_key": spec["key"],
                f"{TAG}trial_id": trial_id,
                f"{TAG}study": spec["study"],
                f"{TAG}repeat": str(spec["repeat"]),
                f"{TAG}config": json.dumps(spec, sort_keys=True, default=str),
                **self.run_tags,
            }
            run = self.client.create_run(self.exp_id, run_name=spec.get("run_name"), tags=tags)
            run_id = run.info.run_id
            self._created.add(run_id)
            params = [Param(k, _param(v)) for k, v in TrialConfig(spec).params().items()]
            self.client.log_batch(run_id, params=params)
            if self.datasets:
                self.client.log_inputs(run_id, datasets=data_inputs.inputs(self.datasets))
            self.by_key[spec["key"]] = run_id
            self.last_step[run_id] = 0
        else:  # a resumed trial: same child run, marked running again
            self.client.update_run(run_id, status="RUNNING")
            self.client.set_tag(run_id, f"{TAG}trial_id", trial_id)
            if run_id not in self.model_of and self.hook is not None:
                self._adopt_model(run_id)
        if run_id not in self.model_of and self.hook is not None:
            try:
                self._create_model(run_id, spec)
            except Exception as e:  # the trial's metrics are recorded all the same, unlinked
                self._write_failed("create_logged_model", e)
        return run_id

    def _adopt_model(self, run_id: str) -> None:
        """A stop between creating the run's logged model and tagging the run with it leaves
        the model without the tag: find it by its source run rather than create a second."""
        found = self.client.search_logged_models([self.exp_id], filter_string=f"source_run_id = '{run_id}'")
        if found:
            self.client.set_tag(run_id, MODEL_TAG, found[0].model_id)
            self.model_of[run_id] = found[0].model_id

    def _create_model(self, run_id: str, spec: dict) -> None:
        """The run's logged model, PENDING until the hook logs the trained network into it."""
        from tactile_tune.tracking.model_logging import model_name

        # A hook names its models; without a name of its own, the trial's key, in the characters
        # MLflow allows in a model name (a key holds '/', '=' and '.').
        name = getattr(self.hook, "model_name", lambda s: model_name(s["key"]))(spec)
        tags = {
            f"{TAG}{k}": str(v)
            for k, v in (("study", spec.get("study")), ("repeat", spec.get("repeat")), ("trial_key", spec["key"]))
            if v is not None
        }
        tags.update(self.run_tags)
        params = {k: _param(v) for k, v in TrialConfig(spec).params().items()}
        model = self.client.create_logged_model(
            self.exp_id, name=name, source_run_id=run_id, tags=tags, params=params, model_type=spec.get("arch")
        )
        self.client.set_tag(run_id, MODEL_TAG, model.model_id)
        self.model_of[run_id] = model.model_id

    def on_trial_result(self, iteration, trials, trial, result, **info) -> None:
        spec = trial_spec(trial)
        if spec["key"] in self.finished or self.run_of.get(trial.trial_id) is None:
            return
        batch = self._batch(self.run_of[trial.trial_id], spec, result)
        if batch is not None:
            self._submit(self.client.log_batch, *batch)

    def _batch(self, run_id: str, spec: dict, result: dict):
        """(run_id, metrics, params, tags) for one reported epoch, or None if recorded already."""
        step = int(result.get("epoch", result.get("training_iteration", 0)))
        if step <= self.last_step.get(run_id, 0):
            return None  # already recorded before an interruption
        now = int(time.time() * 1000)
        model_id = self.model_of.get(run_id)
        metrics = [
            self._metric(k, float(v), now, step, model_id)
            for k, v in result.items()
            if k not in _RAY_KEYS
            and not k.startswith("config/")
            and isinstance(v, (int, float))
            and not isinstance(v, bool)
            and math.isfinite(float(v))
        ]
        metrics.append(Metric("epoch_seconds", float(result.get("time_this_iter_s", 0.0)), now, step, model_id))
        # Where the trial ran (its latest attempt): the trainable reports both once per start.
        tags = [
            RunTag(f"{TAG}{k}", result[k]) for k in ("node", "device", "precision") if isinstance(result.get(k), str)
        ]
        if result.get("diverged") == 1.0:  # (a NaN from a progress.csv gap is not 1)
            tags.append(RunTag(f"{TAG}outcome", "diverged"))
            self.diverged.add(spec["key"])
        self.last_step[run_id] = step
        return run_id, metrics, [], tags

    def _metric(self, key: str, value: float, now: int, step: int, model_id: str | None) -> Metric:
        """One reported number: ``sys_*`` as MLflow's ``system/*``, the rest linked to the
        run's logged model and to the dataset it was computed on."""
        if key.startswith(SYSTEM_PREFIX):
            return Metric(f"system/{key[len(SYSTEM_PREFIX) :]}", value, now, step)
        ds = data_inputs.dataset_of(self.datasets, key)
        name, digest = (ds["name"], ds["digest"]) if ds else (None, None)
        return Metric(key, value, now, step, model_id=model_id, dataset_name=name, dataset_digest=digest)

    def reconcile(self, results) -> list[str]:
        """Record what Ray Tune finished but MLflow missed, and return those keys.

        That happens when the driver died with writes still queued, or when the
        tracking server was away longer than the retries: Ray's state then holds
        the trial as finished, so a resume does not run it again.  Its reported
        results (Ray's ``progress.csv``) and last checkpoint are still there, and
        are written now, each epoch step at most once.
        """
        status = {
            r.data.tags.get(f"{TAG}trial_key"): r.info.status
            for r in children(self.client, self.exp_id, self.parent_id)
        }
        fixed = []
        for res in results:
            if not res.config:  # a trial that never started (Ctrl-C before it): Ray has no config
                continue
            spec = complete_spec(res.config.get("trial", {}), str(res.metrics.get("trial_id", "")))
            key = spec.get("key")
            # Only trials Ray ended normally: an interrupted one has results too.
            if key not in self.terminated or res.error is not None or status.get(key) == FINISHED:
                continue
            rows = res.metrics_dataframe
            if rows is None or rows.empty:
                continue
            run_id = self._ensure_run(spec, str(res.metrics.get("trial_id", "")))
            try:
                self.last_step[run_id] = self._last_step(run_id)
                for row in rows.to_dict("records"):
                    batch = self._batch(run_id, spec, row)
                    if batch is not None:
                        self.client.log_batch(*batch)
                self._complete(run_id, spec, res.checkpoint)
            except BaseException:  # the store failed, or a Ctrl-C came: not left RUNNING
                with contextlib.suppress(Exception):
                    self.client.set_terminated(run_id, KILLED)
                raise
            fixed.append(key)
        return fixed

    def on_checkpoint(self, iteration, trials, trial, checkpoint, **info) -> None:
        self.checkpoints[trial.trial_id] = checkpoint

    def on_trial_complete(self, iteration, trials, trial, **info) -> None:
        self._completed.add(trial.trial_id)
        self._open.pop(trial.trial_id, None)  # closed by _complete
        spec = trial_spec(trial)
        if spec["key"] in self.finished:
            return
        ckpt = self.checkpoints.pop(trial.trial_id, None) or trial.checkpoint
        if self.run_of.get(trial.trial_id) is not None:
            self._submit(self._complete, self.run_of[trial.trial_id], spec, ckpt)
            self.finished.add(spec["key"])

    def _complete(self, run_id: str, spec: dict, ckpt) -> None:
        # Artifacts are logged once, even when this is retried or a resume repeats it: a run
        # created by this session has none until we log them; an older one says so in a tag.
        done_tag = f"{TAG}artifacts"
        model_id = self.model_of.get(run_id)
        logged = run_id in self._logged or (run_id not in self._created and self._artifacts_logged(run_id, model_id))
        if self.hook is not None and ckpt is not None and not logged:
            with ckpt.as_directory() as d:
                self.hook(self.client, run_id, spec, Path(d), model_id)
            self._logged.add(run_id)
            logged = True
        if model_id is not None and not logged:  # no checkpoint: the model holds no network
            self.client.finalize_logged_model(model_id, "FAILED")
        tags = [RunTag(f"{TAG}outcome", self._outcome(run_id, spec))]
        self.client.log_batch(run_id, tags=tags + [RunTag(done_tag, "logged")] * logged)
        self.client.set_terminated(run_id, FINISHED)

    def _artifacts_logged(self, run_id: str, model_id: str | None) -> bool:
        """Whether an earlier session logged this run's artifacts: it says so in a tag, or,
        stopped between the model and that tag, its model is READY and linked to the run
        (the hooks log the model last, so everything before it is in)."""
        if self.client.get_run(run_id).data.tags.get(f"{TAG}artifacts") == "logged":
            return True
        if model_id is None or self.client.get_logged_model(model_id).status != LoggedModelStatus.READY:
            return False
        return linked(self.client, run_id, model_id)

    def _outcome(self, run_id: str, spec: dict) -> str:
        """``completed``; ``diverged``; or ``stopped``: ended early by the scheduler (ASHA)
        before its last epoch, a result with its last metrics, not a failure."""
        if spec["key"] in self.diverged:
            return "diverged"
        # A trial that reports once says so (``last_step``): an nshot search trial's
        # ``epochs`` is NK's own knob, not the steps it reports.
        epochs = spec.get("last_step", spec.get("epochs"))
        if isinstance(epochs, int) and 0 < self.last_step.get(run_id, epochs) < epochs:
            return "stopped"
        return "completed"

    def on_trial_error(self, iteration, trials, trial, **info) -> None:
        self._open.pop(trial.trial_id, None)  # closed as FAILED below
        run_id = self.run_of.get(trial.trial_id)
        message = _error_line(trial)
        if self.disk is not None:
            self.disk.report(message)
        self.failed[trial_spec(trial)["key"]] = message
        if run_id is not None:
            tags = [RunTag(f"{TAG}outcome", "crashed"), RunTag(f"{TAG}error", message[:5000])]
            self._submit(self.client.log_batch, run_id, [], [], tags)
            self._submit(self.client.set_terminated, run_id, FAILED)
            if run_id in self.model_of:
                self._submit(self.client.finalize_logged_model, self.model_of[run_id], "FAILED")


SYSTEM_PREFIX = "sys_"  # a trainable's own CPU and memory numbers: logged as system/<rest>


def ray_results(trial) -> list[dict]:
    """The results Ray Tune's driver recorded for a trial (its ``result.json``), oldest first.

    The driver writes the file on every result, flushed, before the callbacks
    after it run; on a remote storage path the driver's staging copy is newest.
    """
    text = ""
    for folder in (getattr(trial, "local_path", None), getattr(trial, "path", None)):
        try:
            text = (Path(folder) / "result.json").read_text()
            break
        except (OSError, TypeError):
            continue
    rows = []
    for line in text.splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:  # a line cut short by the kill
            continue
    return rows


def _param(value) -> str:
    return ",".join(map(str, value)) if isinstance(value, (list, tuple)) else str(value)


def _error_line(trial) -> str:
    """The last line of the trial's error (the exception), not the whole traceback."""
    try:
        text = Path(trial.error_file).read_text() if trial.error_file else ""
    except OSError:
        text = ""
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else "trial failed"
