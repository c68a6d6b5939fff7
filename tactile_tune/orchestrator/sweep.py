"""Running a sweep plan on Ray Tune, with MLflow as its record.

Order matters for bad input: everything the user gave is checked (plan, data,
storage, tracking store) before any Ray instance, MLflow run or sweep state is
created, so a refused command leaves nothing behind and damages nothing.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import logging
import os
import re
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tactile_tune.errors import InputError, Interrupted, SweepFailure
from tactile_tune.orchestrator import disk_full, state_folder, storage_uri
from tactile_tune.orchestrator.interrupt import Watch, lost_ctrl_c_callback, sigint_watch
from tactile_tune.orchestrator.lock import sweep_lock
from tactile_tune.search_spaces.base import SweepPlan
from tactile_tune.search_spaces.registry import Prepared, Space
from tactile_tune.tracking import store
from tactile_tune.tracking.store import TAG

NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")


@dataclass
class RunOptions:
    name: str | None = None
    data: Path | None = None
    tracking_uri: str | None = None
    storage: str | None = None
    address: str | None = None
    cpus_per_trial: float = 1.0
    gpus_per_trial: float = 0.0
    max_concurrent: int | None = None
    max_failures: int = 2  # retries of a trial from its last checkpoint (see docs/cluster.md)
    resume: bool = False
    retry_errored: bool = True
    overwrite: bool = False
    cache_dir: Path = field(default_factory=lambda: Path.cwd() / ".tactile_tune")
    progress: str = "auto"  # live (a terminal), plain (lines), quiet; auto picks live or plain
    # --overwrite: called with what would be discarded, before anything is; raises to refuse
    confirm_overwrite: Callable[[str], None] | None = None
    # The end of the sweep: (tracking URI, client, parent run id) -> the console summary rows (the
    # CLI passes reports.publish_sweep, which writes and logs the report); None: no report, no summary.
    publish: Callable[[str, Any, str], list[tuple]] | None = None
    # At the end: each network's best model (by validation) registered, alias best (docs/models.md).
    register: bool = True
    # When the command started (time.monotonic()): a --budget counts from here.
    started: float = field(default_factory=time.monotonic)


@dataclass(frozen=True)
class SweepContext:
    """What every phase of one sweep works on, once its places are checked and its record is open."""

    space: Space
    plan: SweepPlan
    prepared: Prepared
    opts: RunOptions
    name: str
    storage: str  # Ray Tune's storage path or URI
    uri: str  # the MLflow store's
    client: Any  # its MlflowClient
    exp_id: str
    parent_id: str
    via_client: bool  # a ray:// address: each Tune run goes to the head (cluster.fit_on_head)


@dataclass(frozen=True)
class FitJob:
    """One Ray Tune run of a sweep (its trials, or a search's confirmation): all ``fit_job`` needs,
    picklable, since through a Ray Client it runs on the head node (``cluster.fit_on_head``)."""

    plan: SweepPlan
    prepared: Prepared
    opts: RunOptions
    name: str  # the Tune experiment's folder under storage: the sweep's, or <sweep>-best
    storage: str
    uri: str
    exp_id: str
    parent_id: str
    resume: bool  # Ray Tune's state of this run exists: restore it
    cost: Callable[[dict], float]  # the space's Space.cost: a module function travels by name
    owner: state_folder.Owner  # what its state folder's marker says: whose the folder is


@dataclass
class Outcome:
    name: str
    total: int
    finished: int
    failed: dict[str, str]
    interrupted: bool
    summary: list
    columns: tuple[str, ...]
    tracking_uri: str
    write_errors: list[str]
    space: str = ""
    caption: str = ""
    raced: str = ""  # a raced sweep: why its racing ended (budget, done: every comparison settled)


def run_sweep(space: Space, plan: SweepPlan, opts: RunOptions) -> Outcome:
    # mlflow.set_tracking_uri also exports MLFLOW_TRACKING_URI; undo that afterwards so a
    # second sweep in the same process resolves its own store.
    saved = os.environ.get("MLFLOW_TRACKING_URI")
    try:
        return _run_sweep(space, plan, opts)
    finally:
        import mlflow

        mlflow.set_tracking_uri(saved)
        if saved is None:
            os.environ.pop("MLFLOW_TRACKING_URI", None)


def _run_sweep(space: Space, plan: SweepPlan, opts: RunOptions) -> Outcome:
    from tactile_tune.orchestrator.ray_session import connect

    name = opts.name or f"{plan.space}-{plan.study}-{plan.profile}"
    if not NAME_RE.match(name):
        raise InputError(f"bad sweep name {name!r}: use letters, digits, '.', '_' or '-'")
    uri, address, via_client, storage = _check_where(opts)
    if space.check_data is not None:  # e.g. --shots against the data, before any is generated
        space.check_data(plan, opts.data)
    # Held to the end: a second live run of this name is refused; a killed run's is stale.
    with sweep_lock(storage_uri.join(storage, name), name):
        state_exists = _check_state(plan, opts, uri, storage, name)
        prepared = _prepare(space, plan, opts, address, via_client, uri, storage)
        client, exp_id, parent = _open_record(plan, opts, uri, storage, name, state_exists)
        # A sweep stopped before Ray Tune first saved its state (Ctrl-C as its trials were
        # about to start) resumes as a new Tune experiment under its run: trials MLflow
        # holds as finished are skipped in any case (see fit_job).
        tune_resume = opts.resume and state_exists
        connect(address)
        try:
            parent_id = _start_parent(client, exp_id, parent, plan, prepared, name)
            ctx = SweepContext(space, plan, prepared, opts, name, storage, uri, client, exp_id, parent_id, via_client)
            return _phases(ctx, tune_resume)
        except KeyboardInterrupt:  # Ctrl-C where Ray Tune's handler is not (yet, or any more)
            # The parent run may exist without its id here (Ctrl-C as it was created): look it up.
            found = store.find_parent(client, exp_id, name)
            if found is None:  # stopped before the sweep had a record: nothing to resume
                raise
            _mark_stopped(client, exp_id, found.info.run_id)
            raise Interrupted(name) from None


def _check_where(opts: RunOptions) -> tuple[str, str | None, bool, str]:
    """The tracking store, the Ray address and the storage, checked before anything is created:
    (the store's URI, the address or None, whether it is a Ray Client's, the storage path)."""
    from tactile_tune.orchestrator.cluster import check_store
    from tactile_tune.orchestrator.ray_session import check_address, is_client_address

    uri = store.resolve_uri(opts.tracking_uri)
    store.check_reachable(uri)
    address = opts.address or os.environ.get("RAY_ADDRESS")
    via_client = is_client_address(address)  # a Ray Client: the Tune driver runs on the head
    storage = _storage_path(opts.storage, via_client)
    if via_client:
        check_store(uri, nodes=1, client=True)
    if address:
        check_address(address)
    else:
        _check_local_cpus(opts.cpus_per_trial)
        if opts.gpus_per_trial > 0:
            _check_local_gpus(opts.gpus_per_trial)
    return uri, address, via_client, storage


def _check_state(plan: SweepPlan, opts: RunOptions, uri: str, storage: str, name: str) -> bool:
    """The data file, and a --resume's sweep, checked under the lock; whether Ray Tune's state exists."""
    if opts.data is not None and not opts.data.is_file():
        raise InputError(f"data file {opts.data} does not exist")
    # The folders this run would write: one of someone else's (a user's files, a sweep of
    # another space or name) is refused, so our marker never claims it.
    folders = _folders_of(storage, name, plan.space)
    if plan.search is not None:
        state_folder.check_claim(storage, f"{name}-best", name, plan.space, "best")
    if opts.overwrite:  # what it would delete, vetted before Ray starts (and again before deleting)
        for folder in folders:
            state_folder.owned_entries(storage, folder)
    state_exists = storage_uri.exists(storage, name, "tuner.pkl")
    if state_exists and not storage_uri.whole_pickle(storage, name, "tuner.pkl"):
        # Stopped as Ray Tune wrote it: resumed as a new Tune experiment under the sweep's run,
        # like a sweep stopped before it was written (finished trials are skipped in any case).
        state_exists = False
    if opts.resume and not state_exists and not store.has_sweep(uri, plan.space, name):
        raise InputError(f"no sweep named {name!r} to resume (no Ray Tune state in {storage_uri.join(storage, name)})")
    if opts.resume:  # Tuner.restore unpickles the folder's state: only from one that is this user's alone
        for folder in (name, f"{name}-best") if plan.search is not None else (name,):
            if storage_uri.exists(storage, folder, "tuner.pkl"):
                state_folder.check_trusted(storage, folder)
    return state_exists


def _prepare(
    space: Space, plan: SweepPlan, opts: RunOptions, address: str | None, via_client: bool, uri: str, storage: str
) -> Prepared:
    """The plan's data and trainable; on a cluster, joined now: what it needs is checked before
    anything is written.  Data errors surface here."""
    if not address:
        return _prepare_while_ray_starts(space, plan, opts)
    from tactile_tune.orchestrator.cluster import check_cluster
    from tactile_tune.orchestrator.ray_session import connect

    connect(address)
    check_cluster(uri, storage, via_client, opts.cpus_per_trial, opts.gpus_per_trial)
    return space.prepare(plan, opts.data, opts.cache_dir)


def _open_record(plan: SweepPlan, opts: RunOptions, uri: str, storage: str, name: str, state_exists: bool):
    """The MLflow store, the space's experiment and the sweep's parent run (None: a new sweep);
    a name in use is refused without --resume or --overwrite, and discarded with --overwrite."""
    import mlflow
    from mlflow.tracking import MlflowClient

    mlflow.set_tracking_uri(uri)
    client = MlflowClient(uri)
    exp_id = store.experiment_id(client, plan.space)
    parent = store.find_parent(client, exp_id, name)
    if opts.resume and parent is None:
        raise InputError(f"no sweep named {name!r} to resume in {store.redact(uri)}")
    folders = _folders_of(storage, name, plan.space)
    if opts.resume:
        _check_parents(client, folders, parent, storage, name, uri)
    elif state_exists or parent or any(state_folder.read(storage, f) is not None for f in folders):
        if not opts.overwrite:
            raise InputError(
                f"a sweep named {name!r} already exists; add --resume to continue it or --overwrite to start it again"
            )
        _discard(client, exp_id, parent, storage, name, plan.space, uri, opts.cache_dir, opts.confirm_overwrite)
        parent = None
    return client, exp_id, parent


def _start_parent(client, exp_id: str, parent, plan: SweepPlan, prepared: Prepared, name: str) -> str:
    """The sweep's parent run, created, or (a resume) checked against the plan and reopened; its id."""
    if parent is None:
        parent = _create_parent(client, exp_id, plan, prepared, name)
    else:
        digest = plan.digest()
        if parent.data.tags.get(f"{TAG}plan", digest) != digest:
            raise InputError(
                f"--resume of {name!r} with a different plan (trials or their "
                f"settings changed); resume with the original options, or use a new --name"
            )
        client.update_run(parent.info.run_id, status="RUNNING")
    parent_id = parent.info.run_id
    client.set_tag(parent_id, f"{TAG}state", "running")
    return parent_id


def _create_parent(client, exp_id: str, plan: SweepPlan, prepared: Prepared, name: str):
    parent = client.create_run(
        exp_id,
        run_name=name,
        tags={
            f"{TAG}role": "sweep",
            f"{TAG}sweep": name,
            f"{TAG}data": prepared.data_tag,
            f"{TAG}profile": plan.profile,
            f"{TAG}study": plan.study,
            f"{TAG}space": plan.space,
            f"{TAG}trials": str(plan.total),
            "mlflow.note.content": _description(plan, name),
            f"{TAG}plan": plan.digest(),
            **({f"{TAG}search": plan.search.to_json()} if plan.search else {}),
            **({f"{TAG}repeats": f"auto {plan.race.n_min} {plan.race.n_max}"} if plan.race else {}),
            f"{TAG}options": json.dumps(
                {k: v for k, v in plan.options.items() if k != "space_file"}, sort_keys=True, default=str
            ),
        },
    )
    if plan.options.get("space_file"):  # a user-defined space: rerunnable from its record
        client.log_text(parent.info.run_id, plan.options["space_file"], "space.yaml")
    return parent


def _phases(ctx: SweepContext, tune_resume: bool):
    """The sweep's trials (a search: then its confirmation trials), then its record and report."""
    from tactile_tune.orchestrator.cluster import fit_on_head

    fit = functools.partial(fit_on_head, fit_job) if ctx.via_client else fit_job
    plan, name = ctx.plan, ctx.name
    # What the state folders' markers say: whose they are (see state_folder).
    owner = state_folder.Owner(name, name, plan.space, ctx.parent_id, store.redact(ctx.uri))
    job = FitJob(
        plan,
        ctx.prepared,
        ctx.opts,
        name,
        ctx.storage,
        ctx.uri,
        ctx.exp_id,
        ctx.parent_id,
        tune_resume,
        ctx.space.cost,
        owner,
    )
    loggers = [fit(job)]
    if plan.search is not None and not getattr(loggers[0], "interrupted", False):
        confirm = _confirmation(ctx.space, plan, ctx.client, ctx.exp_id, ctx.parent_id)
        if confirm is not None:
            if ctx.opts.progress != "quiet":
                print(
                    f"search done; the best configuration now runs as {confirm.total} confirmation trial(s)", flush=True
                )
            best = f"{name}-best"
            loggers.append(
                fit(
                    dataclasses.replace(
                        job,
                        plan=confirm,
                        name=best,
                        resume=storage_uri.exists(ctx.storage, best, "tuner.pkl"),
                        owner=dataclasses.replace(owner, folder=best, phase="best"),
                    )
                )
            )
    try:
        return _finish(ctx, loggers)
    except Exception as e:  # the store went away during the sweep
        raise SweepFailure(
            f"the tracking store {store.redact(ctx.uri)} failed: {str(e).splitlines()[0][:200]}; "
            f"the results are kept in Ray Tune's state"
        ) from None


def _prepare_while_ray_starts(space: Space, plan: SweepPlan, opts: RunOptions):
    """The data (torch's import, the cache or its generation, the K-means fits), readied on a
    thread while the local Ray starts on this one: Ray's start is seconds of waiting on its
    own processes.  Only Ray starts meanwhile, nothing of the sweep is written: a data error
    still surfaces before the MLflow store is opened.  (Ray must start on the main thread:
    a Ray started from another thread hangs in its shutdown.)"""
    from concurrent.futures import ThreadPoolExecutor

    import ray.tune  # noqa: F401  (here: the trainables import it on the thread, while Ray starts here)

    from tactile_tune.orchestrator.ray_session import connect

    with ThreadPoolExecutor(1, thread_name_prefix="prepare") as pool:
        pending = pool.submit(space.prepare, plan, opts.data, opts.cache_dir)
        try:
            connect(None)
        except BaseException:
            pending.cancel()
            raise
        return pending.result()  # data errors surface here


def _description(plan: SweepPlan, name: str) -> str:
    """The parent run's description in the MLflow UI (Markdown)."""
    return (
        f"{plan.description}\n\nEach child run is one trial. The paper's tables and figures are "
        f"under Artifacts, `report/report.html` (or `report.md`), once the sweep ends; rebuild them "
        f"with `tactile-tune report {plan.space} --sweep {name}`."
    )


def _confirmation(space: Space, plan: SweepPlan, client, exp_id, parent_id) -> SweepPlan | None:
    """The best searched configuration again (glove: with fresh seeds; nshot: on the protocol's
    class splits); None while the search is unfinished."""
    metric = plan.search.metric
    runs = [r for r in store.children(client, exp_id, parent_id) if r.data.tags.get(f"{TAG}study") == plan.study]
    if sum(r.info.status in (store.FINISHED, store.FAILED) for r in runs) < plan.search.trials:
        return None
    complete = [r for r in runs if store.completed(r) and metric in r.data.metrics]
    if not complete:
        return None
    best = max(complete, key=lambda r: r.data.metrics[metric])
    spec = json.loads(best.data.tags[f"{TAG}config"])
    return SweepPlan(
        plan.space,
        "best",
        plan.profile,
        space.best_trials(spec, plan.search.repeats),
        description=f"the best configuration of {plan.study}",
        options=plan.options,
    )


def _finish(ctx: SweepContext, loggers) -> Outcome:
    """The record closed (children a stop left running, the parent's coverage and state), the
    best models registered, the report published; what the command prints."""
    plan, prepared, client, exp_id, parent_id = ctx.plan, ctx.prepared, ctx.client, ctx.exp_id, ctx.parent_id
    runs = store.children(client, exp_id, parent_id)
    for run in runs:
        # Ray Tune has returned, so no trial runs any more: a child still marked running was
        # stopped by Ctrl-C (its run was created or reopened as the stop came).
        if run.info.status == "RUNNING":
            client.set_terminated(run.info.run_id, store.KILLED)
    done = {r.data.tags.get(f"{TAG}trial_key") for r in runs if r.info.status == store.FINISHED}
    expected = {t.key for t in plan.trials} if plan.search is None else done
    finished = len(done & expected)
    failed = {k: v for lg in loggers for k, v in lg.failed.items()}
    errors = [e for lg in loggers for e in lg.write_errors]
    stopped = any(getattr(lg, "interrupted", False) for lg in loggers)
    if plan.race is not None:  # the racing decided how many run: it ended, or it was stopped
        interrupted = stopped or any(getattr(lg, "raced", "interrupted") == "interrupted" for lg in loggers)
        coverage = f"{finished} trials, raced (at most {plan.total})"
        client.set_tag(parent_id, f"{TAG}trials", str(len(runs)))  # what the racing ran: the report's total
    else:
        interrupted = finished + len(failed) < plan.total or stopped
        coverage = f"{finished} of {plan.total} trials"
    client.set_tag(parent_id, f"{TAG}coverage", coverage)
    client.set_tag(parent_id, f"{TAG}state", "interrupted" if interrupted else "finished")
    if ctx.opts.register and not interrupted:  # an interrupted sweep registers nothing; its resume does, once
        from tactile_tune.tracking.registry import register_best

        try:
            register_best(client, plan.space, exp_id, parent_id, prepared.metric)
        except Exception as e:  # the results are recorded; the registry is a convenience on top
            errors.append(f"register_best: {str(e).splitlines()[0][:300] if str(e) else type(e).__name__}")
    publish = ctx.opts.publish
    summary = publish(ctx.uri, client, parent_id) if publish is not None else []
    client.set_terminated(parent_id, store.KILLED if interrupted else store.FINISHED)
    return Outcome(
        ctx.name,
        plan.total,
        finished,
        failed,
        interrupted,
        summary,
        prepared.summary_columns,
        ctx.uri,
        errors,
        plan.space,
        prepared.summary_caption,
        _racing_end(loggers) if plan.race is not None else "",
    )


def fit_job(job: FitJob):
    """One Ray Tune run of the sweep, recorded by the MLflow callback; returns the callback."""
    from ray import tune

    from tactile_tune.orchestrator.progress import ProgressLine
    from tactile_tune.tracking.mlflow_callback import MlflowSweepLogger

    plan, prepared, opts, name = job.plan, job.prepared, job.opts, job.name
    uri, exp_id, parent_id, resume, cost = job.uri, job.exp_id, job.parent_id, job.resume, job.cost
    logger = MlflowSweepLogger(
        uri,
        exp_id,
        parent_id,
        {f"{TAG}data": prepared.data_tag, f"{TAG}profile": plan.profile, f"{TAG}sweep": name},
        prepared.artifact_hook,
    )
    # Trials MLflow already holds as finished are skipped, even where Ray's own state
    # (snapshotted every few seconds) did not see them end before an interruption.
    done = frozenset(
        r.data.tags[f"{TAG}trial_key"]
        for r in store.children(logger.client, exp_id, parent_id)
        if r.info.status == store.FINISHED and f"{TAG}trial_key" in r.data.tags
    )
    param_space, search_kwargs = _space(plan, opts, name, prepared.metric)
    racer = deadline = None
    if plan.race is not None:
        # A raced sweep resumes from its MLflow record alone, as a new Tune experiment in its
        # folder: the searcher is rebuilt from what finished, and the budget starts again.
        racer, deadline, search_kwargs = _racing(plan, prepared, opts, logger.client, exp_id, parent_id, cost)
        param_space, resume = {}, False
        if racer.ended_before:  # nothing to run: Tune is not started, and the record is kept as it is
            logger.raced = racer.ended_before
            return logger
    progress = ProgressLine(
        prepared.metric,
        plan.total,
        {t.key: cost(t.config) for t in plan.trials},
        skip=done,
        mode=opts.progress,
        raced=racer is not None,
        deadline=deadline,
    )
    watch = Watch()
    callbacks = [logger, progress, lost_ctrl_c_callback(watch)]
    trainable = tune.with_resources(
        tune.with_parameters(prepared.trainable, done=done, **prepared.params),
        {"cpu": opts.cpus_per_trial, "gpu": opts.gpus_per_trial},
    )
    # Ray warns once per trial that never started (it has no result file), both when
    # Tuner.restore reads the stopped sweep back and when fit ends after a Ctrl-C: forty lines
    # of noise under the resume command. The MLflow record says what ran.
    logging.getLogger("ray.tune.analysis.experiment_analysis").setLevel(logging.ERROR)
    tuner = _tuner(job, resume, trainable, param_space, search_kwargs, callbacks)
    with sigint_watch(watch), disk_full.watch() as disk:
        logger.disk = disk
        try:
            results = tuner.fit()
        except Exception:  # a full disk also truncates the files fit reads back at its end
            if not disk.full:
                raise
        finally:
            progress.close()
            logger.flush()
            logger.disk = None
        if disk.full:
            _mark_stopped(logger.client, logger.exp_id, logger.parent_id)
    if disk.full:
        raise SweepFailure(
            f"no space left on the disk ({disk.full}); the sweep stopped, and what "
            f"it finished is kept: free some space, then resume"
        ) from None
    logger.interrupted = watch.interrupted
    try:
        if racer is not None:
            logger.raced = _record_racing(logger.client, parent_id, racer, plan.race)
        repaired = logger.reconcile(results)
    except Exception as e:
        raise SweepFailure(
            f"the tracking store {store.redact(uri)} failed: {str(e).splitlines()[0][:200]}; "
            f"the results are kept in Ray Tune's state"
        ) from None
    if repaired:
        print(f"recorded {len(repaired)} trial(s) Ray Tune had finished but MLflow had missed")
    return logger


def _tuner(job: FitJob, resume: bool, trainable, param_space: dict, search_kwargs: dict, callbacks: list):
    """The run's Tuner: new, with the folder marked ours, or (``resume``) Ray Tune's stored one
    restored, with this session's callbacks bound in place of the pickled ones."""
    from ray import tune

    if resume:
        state_folder.check_trusted(job.storage, job.name)  # again, as late as can be: restore runs its pickles
        tuner = tune.Tuner.restore(
            storage_uri.join(job.storage, job.name),
            trainable,
            resume_unfinished=True,
            resume_errored=job.opts.retry_errored,
            param_space=param_space,
        )
        # Rebind the callbacks: the pickled ones would write with the old session's settings.
        # Private: Tuner.restore takes no RunConfig (tests/test_library_contracts.py checks it).
        tuner._local_tuner.get_run_config().callbacks = callbacks
    else:
        state_folder.mark(job.storage, job.owner)  # what proves the folder ours to a later --overwrite
        tuner = tune.Tuner(
            trainable,
            param_space=param_space,
            tune_config=tune.TuneConfig(
                reuse_actors=True,
                trial_dirname_creator=_trial_dirname,
                trial_name_creator=_trial_dirname,
                **search_kwargs,
            ),
            run_config=tune.RunConfig(
                name=job.name,
                storage_path=job.storage,
                callbacks=callbacks,
                verbose=0,
                checkpoint_config=tune.CheckpointConfig(num_to_keep=1),
                failure_config=tune.FailureConfig(max_failures=job.opts.max_failures),
            ),
        )
    return tuner


def _racing(plan: SweepPlan, prepared: Prepared, opts: RunOptions, client, exp_id: str, parent_id: str, cost):
    """``--repeats auto``: (the racing searcher, the budget's deadline or None, TuneConfig's
    settings).  The searcher starts from the record (``racing.rebuild``); the cost model from
    one epoch measured here; the deadline counts from the command's start."""
    from ray.tune.search import ConcurrencyLimiter

    from tactile_tune.orchestrator import budget
    from tactile_tune.orchestrator.racing import rebuild
    from tactile_tune.reports.findings import ENDED

    race = plan.race
    slots = _slots(opts)
    ended = client.get_run(parent_id).data.tags.get(f"{TAG}racing")
    # An ended race runs no trial, so there is no rate to time (and none is recorded for it).
    rate = 1.0 if ended in ENDED else budget.calibrate(plan.trials, prepared.params["bundle"], cost)[0]
    deadline = None if race.budget_s is None else opts.started + race.budget_s
    searcher = rebuild(
        plan.trials,
        _raced_records(client, exp_id, parent_id, plan, opts.retry_errored),
        cost_s=budget.CostModel(rate, cost),
        deadline=deadline,
        references=race.references,
        n_min=race.n_min,
        n_max=race.n_max,
        metric=prepared.metric,
        mode="max",
    )
    if ended in ENDED:
        # Its verdicts closed out each comparison at its last look; more repeats would test
        # them a second time at the level already spent (reports/sequential.py).
        searcher.finished = searcher.ended_before = ended
        print(
            f"the race of {plan.space} sweep ended ({ended}) and its verdicts are final: no repeats are "
            f"added; to race further, start a new sweep with --name",
            flush=True,
        )
    elif opts.progress != "quiet":
        taken = searcher.results.keys()
        todo = sum(t.key not in taken for t in searcher.racing.first_pass)
        left = None if deadline is None else max(0.0, deadline - time.monotonic())
        print(budget.first_pass_line(searcher.first_pass_s(), slots, left, todo), flush=True)
    kwargs = {
        "search_alg": ConcurrencyLimiter(searcher, max_concurrent=slots),
        "num_samples": len(plan.trials),
        "metric": prepared.metric,
        "mode": "max",
    }
    return searcher, deadline, kwargs


def _racing_end(loggers) -> str:
    ends = [getattr(lg, "raced", "interrupted") for lg in loggers]
    if "budget" in ends:
        return "budget spent"
    return "every comparison settled" if ends and all(e == "done" for e in ends) else "interrupted"


def _slots(opts: RunOptions) -> int:
    """Trials that run at once: --max-concurrent, else the cluster's CPUs over a trial's."""
    import ray

    return opts.max_concurrent or max(1, int(ray.cluster_resources().get("CPU", 1) // opts.cpus_per_trial))


def _raced_records(client, exp_id: str, parent_id: str, plan: SweepPlan, retry_errored: bool) -> list:
    """(config, values) of each trial of the plan the record holds as ended, for ``racing.rebuild``:
    a finished trial's metrics at the epochs the racing reads it, ``{}`` for one that diverged
    (or failed, when failed trials are not run again).  A trial stopped midway runs again."""
    from tactile_tune.orchestrator.racing import Racing
    from tactile_tune.reports.record import usable

    by_key = {t.key: t for t in plan.trials}
    reads = Racing(plan.trials, plan.race.references, plan.race.n_min, plan.race.n_max).reads
    out = []
    for run in store.children(client, exp_id, parent_id):
        key = run.data.tags.get(f"{TAG}trial_key")
        if key not in by_key:
            continue
        status = run.info.status
        if status == "FAILED" and not retry_errored or status == store.FINISHED and not usable(run):
            out.append((by_key[key].config | {"key": key}, {}))
        elif status == store.FINISHED:
            values = {}
            for epoch, metrics in reads.get(key, {}).items():
                for m in metrics:
                    hist = [h.value for h in client.get_metric_history(run.info.run_id, m) if h.step == int(epoch)]
                    if hist:
                        values.setdefault(epoch, {})[m] = hist[-1]
            out.append((by_key[key].config | {"key": key}, values))
    return out


def _record_racing(client, parent_id: str, searcher, race) -> str:
    """The racing's end on the sweep's run: ``racing.json`` (each comparison's repeats and why it
    stopped, for the report) and the tag ``racing`` (budget, done, or interrupted); that tag."""
    end = searcher.finished or "interrupted"
    client.log_dict(
        parent_id,
        {
            "end": end,
            "n_min": race.n_min,
            "n_max": race.n_max,
            "budget_s": race.budget_s,
            "seconds_per_unit": searcher.cost_s.rate,
            "first_seconds_per_unit": searcher.cost_s.first_rate,
            "stops": searcher.stops_json(),
            "chosen_left_s": searcher.chosen_left_s,
        },
        "racing.json",
    )
    client.set_tag(parent_id, f"{TAG}racing", end)
    return end


def _mark_stopped(client, exp_id, parent_id) -> None:
    """A sweep stopped outside Ray Tune's handling (a full disk; Ctrl-C before its trials or
    in its report): mark its open runs stopped, where the store still takes a write (one
    try each; a resume marks them in any case)."""
    with contextlib.suppress(Exception):
        for run in store.children(client, exp_id, parent_id):
            if run.info.status == "RUNNING":
                with contextlib.suppress(Exception):
                    client.set_terminated(run.info.run_id, store.KILLED)
        client.set_tag(parent_id, f"{TAG}state", "interrupted")
        client.set_terminated(parent_id, store.KILLED)


def _space(plan: SweepPlan, opts: RunOptions, name: str, metric: str) -> tuple[dict, dict]:
    """Ray Tune's param_space and TuneConfig settings: a grid of keyed trials, or an
    Optuna search (persisted in ``<cache>/optuna/<name>.db``) with an optional ASHA."""
    from ray import tune

    if plan.search is None:
        return (
            {"trial": tune.grid_search([t.wire() for t in plan.trials])},
            {"max_concurrent_trials": opts.max_concurrent},
        )
    import optuna
    from ray.tune.schedulers import ASHAScheduler
    from ray.tune.search import ConcurrencyLimiter
    from ray.tune.search.optuna import OptunaSearch

    from tactile_tune.search_spaces.search import make_sampler

    s = plan.search
    optuna.logging.set_verbosity(optuna.logging.WARNING)  # its INFO lines would break the progress view
    db = opts.cache_dir / "optuna" / f"{name}.db"
    db.parent.mkdir(parents=True, exist_ok=True)
    searcher = OptunaSearch(
        sampler=make_sampler(s.sampler, s.seed), study_name=name, storage=optuna.storages.RDBStorage(f"sqlite:///{db}")
    )
    slots = _slots(opts)
    scheduler = (
        ASHAScheduler(time_attr="epoch", max_t=s.base["epochs"], grace_period=1, reduction_factor=2)
        if s.scheduler == "asha"
        else None
    )
    # A diverged trial's last result has no metric: Optuna records it as pruned.
    os.environ["TUNE_DISABLE_STRICT_METRIC_CHECKING"] = "1"
    space = {"trial": {**s.base, **{k: d.to_tune() for k, d in s.params.items()}}}
    return space, {
        "search_alg": ConcurrencyLimiter(searcher, max_concurrent=slots),
        "num_samples": s.trials,
        "scheduler": scheduler,
        "metric": metric,
        "mode": "max",
    }


def _check_local_cpus(cpus: float) -> None:
    """A local Ray has this machine's CPUs; a trial asking for more would wait forever."""
    have = os.cpu_count() or 1
    if cpus > have:
        raise InputError(
            f"--cpus-per-trial={cpus:g} is more than this machine's {have} CPUs; "
            f"use --address to run on a cluster with bigger nodes"
        )


def _check_local_gpus(gpus: float) -> None:
    """A local Ray offers the GPUs torch sees; with none, trials would wait forever."""
    import torch

    if torch.cuda.device_count() == 0:
        raise InputError(
            f"--gpus-per-trial={gpus:g} but this machine has no CUDA GPU; "
            f"use --address to run on a cluster that has GPUs"
        )


def _trial_dirname(trial) -> str:
    return f"trial_{trial.trial_id}"


def _storage_path(storage: str | None, client: bool = False) -> str:
    """A URI as given (s3://, gs://, file://...), else a writable local path."""
    if storage and "://" in storage:
        return storage.rstrip("/")
    if client:
        raise InputError(
            "with a ray:// address, give --storage as a URI that this machine and "
            "every node reach (s3://bucket/path, gs://..., or file:///shared/path)"
        )
    path = Path(storage or Path.cwd() / "ray_results").expanduser().resolve()
    probe = path
    while not probe.exists():
        probe = probe.parent
    try:  # really try (os.access says yes to root everywhere, /proc included); leave nothing
        tempfile.TemporaryDirectory(dir=probe).cleanup()
    except OSError:
        raise InputError(f"storage path {path} is not writable") from None
    return str(path)


def _folders_of(storage: str, name: str, space: str) -> list[str]:
    """The state folders of sweep ``name`` there are, which ``--overwrite`` would delete: its
    own (refused here where it is someone else's), and ``<name>-best``, a search's
    confirmation trials, unless its marker says it is another sweep's: that one is left
    alone.  (An unmarked ``<name>-best`` holding files is listed, for owned_entries to
    refuse: it may be anyone's.)"""
    out = [name] if state_folder.check_claim(storage, name, name, space) is not None else []
    best = f"{name}-best"
    owner = state_folder.read(storage, best)
    if owner is None and storage_uri.exists(storage, best) and not state_folder.is_empty(storage, best):
        out.append(best)
    elif owner is not None and (owner.folder, owner.sweep, owner.phase, owner.space) == (best, name, "best", space):
        out.append(best)
    return out


def _check_parents(client, folders: list[str], parent, storage: str, name: str, uri: str) -> None:
    """Each folder's marker must name this store's parent run of the sweep: a folder of the
    same name that another store's sweep wrote is not this one's to restore or delete.
    Without a parent run (discarded, or never made), the marker's run must be in this store."""
    from mlflow.exceptions import MlflowException

    for folder in folders:
        owner = state_folder.read(storage, folder)
        if owner is None or not owner.parent:  # an older marker: owned_entries refuses to delete it
            continue
        where = storage_uri.join(storage, folder)
        elsewhere = f"run {owner.parent} in {owner.store or 'another store'}"
        if parent is not None and owner.parent != parent.info.run_id:
            raise InputError(
                f"{where} holds the state of another record of sweep {name!r} ({elsewhere}), not of "
                f"run {parent.info.run_id} in {store.redact(uri)}; pick another --name or --storage"
            )
        if parent is None:
            try:
                client.get_run(owner.parent)
            except MlflowException:
                raise InputError(
                    f"{where} belongs to a sweep recorded in another store ({elsewhere}), not in "
                    f"{store.redact(uri)}; give that --tracking-uri, or move the folder away yourself"
                ) from None


def _discard(
    client,
    exp_id,
    parent,
    storage: str,
    name: str,
    space: str,
    uri: str,
    cache_dir: Path,
    confirm: Callable[[str], None] | None = None,
) -> None:
    """``--overwrite``: delete the old sweep's state and runs (recoverable from MLflow's trash).

    A state folder is deleted only where its marker names this sweep, its space and its
    parent run, and then only the entries of Ray Tune's layout (state_folder.owned_entries).
    Everything that could refuse is checked, and ``confirm`` asked, before anything is
    deleted, so a refusal leaves everything as it was."""
    folders = _folders_of(storage, name, space)
    _check_parents(client, folders, parent, storage, name, uri)
    vetted = {folder: state_folder.owned_entries(storage, folder) for folder in folders}
    runs = store.children(client, exp_id, parent.info.run_id) if parent is not None else []
    if confirm is not None:
        what = [f"{len(runs)} trial run(s) and the sweep's run, to MLflow's trash"] if parent else []
        what += [f"{storage_uri.join(storage, n)}" for n in folders]
        confirm(f"--overwrite discards sweep {name!r}: {'; '.join(what)}")
    for folder, entries in vetted.items():  # the sweep's state, and a search's confirmation phase
        state_folder.remove(storage, folder, entries)
    if parent is not None:
        for run in runs:
            client.delete_run(run.info.run_id)
        client.delete_run(parent.info.run_id)
    (cache_dir / "optuna" / f"{name}.db").unlink(missing_ok=True)


def resume_hint(argv: list[str]) -> str:
    # A store's password or token is not printed (put it back, or give it in the environment).
    args = [store.redact(a) for a in argv if a not in ("--resume", "--overwrite", "--yes")]
    return " ".join(["tactile-tune", *args, "--resume"])
