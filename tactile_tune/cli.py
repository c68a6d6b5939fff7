"""The ``tactile-tune`` command line.

Bad input of any kind ends in one line, ``error: <what is wrong>``, and exit
code 2, with no traceback and nothing created.
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path

import click

from tactile_tune.errors import InputError, Interrupted, SweepFailure


class Cli(click.Group):
    def main(self, *args, **kwargs):
        try:
            return super().main(*args, standalone_mode=False, **kwargs)
        except InputError as e:
            _fail(str(e))
        except SweepFailure as e:
            from tactile_tune.orchestrator.sweep import resume_hint

            argv = sys.argv[1:]
            click.echo(f"error: {e}\nResume with:\n  {resume_hint(argv)}", err=True)
            sys.exit(1)
        except Interrupted as e:  # Ctrl-C once the sweep's run exists, outside Ray Tune's handling
            from tactile_tune.orchestrator.sweep import resume_hint

            argv = sys.argv[1:]
            argv += [] if "--name" in argv else ["--name", e.name]
            click.echo(f"\nInterrupted. Resume with:\n  {resume_hint(argv)}")
            sys.exit(_stop_code())
        except click.exceptions.Abort as e:
            if isinstance(e.__cause__, EOFError):  # a library's, not a prompt's: a failure to show
                raise e.__cause__ from None
            _fail("aborted", code=_stop_code())
        except click.ClickException as e:  # usage errors: unknown command, bad option
            _fail(e.format_message())
        except Exception as e:
            from tactile_tune.files import is_disk_full

            if not is_disk_full(e):
                raise
            _fail(
                f"no space left on the disk: {str(e).splitlines()[0][:200]}; free some space, "
                f"then run the command again",
                code=1,
            )


def _stop_code() -> int:
    """130 for Ctrl-C, 143 for a SIGTERM that ``run`` took as one (orchestrator/interrupt.py)."""
    from tactile_tune.orchestrator.interrupt import exit_code

    return exit_code()


def _fail(msg: str, code: int = 2):
    click.echo(f"error: {msg}", err=True)
    sys.exit(code)


def entry() -> None:
    """The ``tactile-tune`` console script: :func:`main`, then a quick exit.

    Once the command is done and its exit handlers have run (Ray's shutdown, MLflow's,
    temp-file clean-up), the process ends without tearing the interpreter down module by
    module: with torch, Ray and MLflow loaded that teardown took most of a quick command's
    time (``bench/fixed_costs.py``, docs/benchmarks.md), and nothing is written in it.
    """
    import atexit
    import os

    code: int | str | None = 0
    try:
        main()
    except SystemExit as e:
        code = e.code
    if isinstance(code, str):  # sys.exit("message"), as Python itself prints it
        print(code, file=sys.stderr)
        code = 1
    atexit._run_exitfuncs()  # CPython's, private: no public call runs them (tests/test_library_contracts.py)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code or 0)


@click.group(cls=Cli)
@click.version_option(package_name="tactile-tune", prog_name="tactile-tune")
def main() -> None:
    """Reproduce the tactile glove and n-shot papers as Ray Tune sweeps recorded in MLflow."""


@main.command()
@click.argument("space")
@click.option("--profile", default="quick", show_default=True, help="smoke, quick or paper")
@click.option("--study", default="all", show_default=True, help="one study (nshot: transfer, efficiency), or all")
@click.option("--data", type=click.Path(path_type=Path), help="real data file (STAG .mat, materials .npz/.mat)")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE", help="override a fixed value")
@click.option("--methods", help="nshot: comma-separated method names, or all: the profile's methods")
@click.option("--shots", help="nshot: comma-separated n values, e.g. 1,5,10")
@click.option("--splits", type=int, help="nshot: number of class splits S")
@click.option("--runs", type=int, help="nshot: sample draws R per split")
@click.option("--name", help="sweep name (default: <space>-<study>-<profile>)")
@click.option("--resume", is_flag=True, help="continue the stored sweep of this name")
@click.option(
    "--retry-errored/--no-retry-errored",
    default=True,
    show_default=True,
    help="with --resume: run errored trials again, from their last checkpoint",
)
@click.option("--overwrite", is_flag=True, help="discard the stored sweep of this name and start again")
@click.option("--yes", is_flag=True, help="with --overwrite: do not ask (a script must give it)")
@click.option("--tracking-uri", help="MLflow tracking URI (default sqlite:///mlflow.db here)")
@click.option("--storage", help="Ray Tune storage path or URI (default ./ray_results)")
@click.option("--address", help="an existing Ray cluster (auto, host:port or ray://host:port)")
@click.option("--cpus-per-trial", type=float, default=1.0, show_default=True)
@click.option("--gpus-per-trial", type=float, default=0.0, show_default=True)
@click.option("--max-concurrent", type=int, help="cap on trials running at once")
@click.option(
    "--precision",
    type=click.Choice(["auto", "fp32", "bf16", "fp16"]),
    help="arithmetic of training (glove_grid: and scoring); auto (the default) is bf16 "
    "where it was measured not to move results (nshot: native bf16; glove_grid: a CPU with "
    "AVX512-BF16 and no AMX, up to 8 epochs a trial), else fp32; fp16 needs CUDA and glove_grid",
)
@click.option("--amp", is_flag=True, help="the same as --precision fp16 (CUDA mixed precision)")
@click.option("--quiet", is_flag=True, help="print only errors and the final summary")
@click.option(
    "--progress",
    "progress_mode",
    type=click.Choice(["auto", "live", "plain"]),
    default="auto",
    show_default=True,
    help="live: a progress bar (a terminal's default); plain: a line per "
    "finished trial (the default when stdout is not a terminal)",
)
@click.option(
    "--max-failures",
    type=int,
    default=2,
    show_default=True,
    help="retries of a failed trial from its last checkpoint (a lost node, or a crash)",
)
@click.option(
    "--search",
    type=click.Choice(["grid", "optuna"]),
    default="grid",
    show_default=True,
    help="the paper's grids, or an Optuna search: glove_grid's parameters, or with nshot "
    "one method's knobs (--set method=NAME) on knowledge-set episodes",
)
@click.option(
    "--repeats",
    help="glove grids: repeats per value, or auto: 3 each, then more where a verdict is still "
    "open (the quick profile's default, with --budget 15m)",
)
@click.option("--budget", help="with --repeats auto: the wall time the sweep may take, e.g. 15m, 2h, 90s")
@click.option(
    "--max-repeats",
    type=int,
    help="with --repeats auto: the most repeats a value gets (default 10, the paper's)",
)
@click.option("--trials", type=int, default=20, show_default=True, help="--search optuna: trials to run")
@click.option("--sampler", default="tpe", show_default=True, help="--search optuna: tpe, random or qmc")
@click.option("--scheduler", default="fifo", show_default=True, help="fifo, or asha to stop bad trials early")
@click.option(
    "--register/--no-register",
    default=True,
    show_default=True,
    help="at the end, register each network's best model (by validation) in MLflow's model "
    "registry as tactile-tune.<space>.<data>.<network>, alias best (docs/models.md)",
)
def run(
    space,
    profile,
    study,
    data,
    sets,
    methods,
    shots,
    splits,
    runs,
    name,
    resume,
    retry_errored,
    overwrite,
    yes,
    tracking_uri,
    storage,
    address,
    cpus_per_trial,
    gpus_per_trial,
    max_concurrent,
    precision,
    amp,
    max_failures,
    search,
    repeats,
    budget,
    max_repeats,
    trials,
    sampler,
    scheduler,
    quiet,
    progress_mode,
    register,
):
    """Run a sweep of SPACE (glove_grid or nshot), or of a space file (my_space.yaml)."""
    from tactile_tune.orchestrator.interrupt import exit_code, sigterm_as_ctrl_c

    sigterm_as_ctrl_c()  # a scheduler's SIGTERM stops the sweep as Ctrl-C does: exit 143
    from tactile_tune.orchestrator.sweep import RunOptions, resume_hint, run_sweep
    from tactile_tune.reports import publish_sweep
    from tactile_tune.search_spaces.base import parse_sets

    if resume and overwrite:
        raise InputError("--resume and --overwrite exclude each other")
    if quiet and progress_mode != "auto":
        raise InputError(f"--quiet and --progress {progress_mode} exclude each other")
    if (
        not (math.isfinite(cpus_per_trial) and math.isfinite(gpus_per_trial))
        or cpus_per_trial <= 0
        or gpus_per_trial < 0
    ):
        raise InputError("--cpus-per-trial must be a number > 0 and --gpus-per-trial a number >= 0")
    if max_concurrent is not None and max_concurrent < 1:
        raise InputError(f"--max-concurrent={max_concurrent} is out of range: must be >= 1")
    if max_failures < 0:
        raise InputError(f"--max-failures={max_failures} is out of range: must be >= 0")
    if amp and precision not in (None, "fp16"):
        raise InputError(f"--amp is --precision fp16; it contradicts --precision {precision}")
    precision = "fp16" if amp else precision
    set_pairs = parse_sets(list(sets))
    if precision is not None:
        if "precision" in set_pairs:
            raise InputError("give the precision once: --precision or --set precision, not both")
        set_pairs["precision"] = precision
    if set_pairs.get("precision") == "fp16":
        _check_fp16(space, gpus_per_trial)
    race = _race(space, profile, search, set_pairs, repeats, budget, max_repeats)
    if race is not None:  # the grid at the most repeats; the racing searcher picks which run
        set_pairs["repeats"] = str(race.n_max)
    sp, plan = _plan(
        space,
        profile,
        study,
        set_pairs,
        max(1, int(cpus_per_trial)),
        search,
        trials,
        sampler,
        scheduler,
        methods=methods,
        shots=shots,
        splits=splits,
        runs=runs,
    )
    if race is not None:
        plan = _raced(plan, race)
    if not quiet:
        click.echo(f"{plan.description}")
    opts = RunOptions(
        name=name,
        data=data,
        tracking_uri=tracking_uri,
        storage=storage,
        progress="quiet" if quiet else progress_mode,
        address=address,
        cpus_per_trial=cpus_per_trial,
        gpus_per_trial=gpus_per_trial,
        max_concurrent=max_concurrent,
        max_failures=max_failures,
        resume=resume,
        retry_errored=retry_errored,
        overwrite=overwrite,
        confirm_overwrite=None if yes else _ask_before_discarding,
        publish=publish_sweep,
        register=register,
    )
    out = run_sweep(sp, plan, opts)
    _print_summary(out)
    if out.interrupted:
        click.echo(
            f"\nInterrupted: {out.finished} of {'at most ' if out.raced else ''}{out.total} trials finished. "
            f"Resume with:\n"
            f"  {resume_hint(sys.argv[1:] + (['--name', out.name] if not name else []))}"
        )
        sys.exit(exit_code())
    if out.failed or out.write_errors:
        sys.exit(1)


def _ask_before_discarding(what: str) -> None:
    """``--overwrite`` without ``--yes``: a terminal is asked; a script is refused."""
    if not sys.stdin.isatty():
        raise InputError(f"{what}. In a script, add --yes to confirm")
    if not click.confirm(f"{what}. Continue?", default=False):
        raise InputError("nothing discarded: --overwrite not confirmed")


def _check_fp16(space: str, gpus_per_trial: float) -> None:
    """fp16 before the plan is built: the spaces that train in it, and on CUDA only.  A space file
    passes here; its trainable's space checks the precision with its other settings."""
    from tactile_tune.search_spaces import user
    from tactile_tune.search_spaces.registry import all_spaces

    fp16 = [sp.name for sp in all_spaces().values() if "fp16" in sp.precisions]
    if space not in fp16 and not space.endswith(user.SUFFIXES):
        raise InputError(f"precision fp16 applies to {', '.join(fp16)} (on CUDA); {space} trains in auto, fp32 or bf16")
    if gpus_per_trial <= 0:
        raise InputError("precision fp16 runs on CUDA only: add --gpus-per-trial, or use bf16 or fp32")


def _plan(space, profile, study, sets, threads, search, trials, sampler, scheduler, **options):
    """The search space and its plan: a named space's grid or search, or a space file.
    ``options`` are the CLI's space options (``--methods``...), each space's to take or refuse."""
    from tactile_tune.search_spaces import user
    from tactile_tune.search_spaces.registry import all_spaces, get_space

    explicit = click.get_current_context().get_parameter_source
    if user.is_space_file(space):
        for opt in ("profile", "study", "search", "trials", "sampler", "scheduler"):
            if explicit(opt).name == "COMMANDLINE":
                raise InputError(f"--{opt} does not apply to a space file: set it in {Path(space).name}")
        plan = user.load(Path(space), threads, sets)
        return get_space(plan.space), plan
    sp = get_space(space)
    if search == "optuna" or explicit("scheduler").name == "COMMANDLINE":
        if sp.search_plan is None:
            searchable = [s.name for s in all_spaces().values() if s.search_plan is not None]
            raise InputError(f"--search optuna and --scheduler apply to {' and '.join(searchable)}, not {space}")
        if explicit("study").name == "COMMANDLINE":
            raise InputError(sp.study_with_search)
        if search != "optuna":
            raise InputError("--scheduler needs --search optuna")
        return sp, sp.search_plan(profile, sets, threads, trials, sampler, scheduler, **options)
    for opt in ("trials", "sampler"):
        if explicit(opt).name == "COMMANDLINE":
            raise InputError(f"--{opt} needs --search optuna")
    return sp, sp.plan(study=study, profile=profile, sets=sets, threads=threads, **options)


DEFAULT_BUDGET = "15m"  # the quick profile's, with --repeats auto


def _race(space, profile, search, sets, repeats, budget, max_repeats):
    """``--repeats auto`` (the quick glove grid's default) as a ``Race``, ``--repeats N`` as
    ``--set repeats=N``; None for a fixed number of repeats."""
    from tactile_tune.reports.sequential import N_MAX, N_MIN
    from tactile_tune.search_spaces import user
    from tactile_tune.search_spaces.base import Race

    glove = space == "glove_grid" or user.is_space_file(space)  # a space file's trainable: checked in _raced
    if repeats is not None and "repeats" in sets:
        raise InputError("give the repeats once: --repeats or --set repeats, not both")
    if repeats not in (None, "auto"):
        if not re.fullmatch(r"[0-9]+", repeats.strip()):
            raise InputError(f"bad --repeats {repeats!r}: a number of repeats, or auto")
        sets["repeats"] = repeats.strip()
    given = repeats is not None or "repeats" in sets
    auto = repeats == "auto" or (not given and space == "glove_grid" and search != "optuna" and profile == "quick")
    if not auto:
        for opt, value in (("budget", budget), ("max-repeats", max_repeats)):
            if value is not None:
                raise InputError(f"--{opt} needs --repeats auto (a glove grid's repeats raced for its verdicts)")
        return None
    if not glove or search == "optuna":
        raise InputError("--repeats auto applies to glove grids: glove_grid or a space file over the glove trainable")
    n_max = N_MAX if max_repeats is None else max_repeats
    if not N_MIN <= n_max <= 1000:
        raise InputError(f"--max-repeats={n_max} is out of range: must be >= {N_MIN} and <= 1000")
    if budget is None and repeats is None:
        budget = DEFAULT_BUDGET
    budget_s = None if budget is None else parse_duration(budget)
    return Race(N_MIN, n_max, budget_s)


def parse_duration(text: str) -> float:
    """``90s``, ``15m``, ``2h``, ``1h30m``: seconds."""
    m = re.fullmatch(r"\s*(?:(\d+)h)?\s*(?:(\d+)m)?\s*(?:(\d+)s)?\s*", text)
    if not text.strip() or m is None or not any(m.groups()):
        raise InputError(f"bad --budget {text!r}: a duration such as 90s, 15m, 2h or 1h30m")
    h, mi, s = (int(g or 0) for g in m.groups())
    seconds = 3600 * h + 60 * mi + s
    if not 0 < seconds <= 30 * 86400:
        raise InputError(f"--budget {text!r} is out of range: more than 0s and at most 30 days")
    return float(seconds)


def _raced(plan, race):
    """The plan at ``race.n_max`` repeats, as the racing searcher runs it."""
    import dataclasses

    from tactile_tune.orchestrator.progress import duration

    if plan.space != "glove_grid" or plan.search is not None:
        raise InputError("--repeats auto applies to glove grids: glove_grid or a space file over the glove trainable")
    refs = {}
    if plan.study not in _built_in_studies():  # a space file: its first grid point is the reference
        refs = {plan.study: plan.trials[0].config["value"]}
    budget = "no budget" if race.budget_s is None else f"a budget of {duration(race.budget_s)}"
    head = plan.description.rsplit(",", 1)[0] if "repeat(s) per" in plan.description else plan.description
    head = re.sub(r", \d+ trials$", "", head.rstrip("."))
    text = (
        f"{head}; repeats auto: {race.n_min} per value, then up to {race.n_max} where a verdict is "
        f"still open, within {budget}."
    )
    return dataclasses.replace(plan, race=dataclasses.replace(race, references=refs), description=text)


def _built_in_studies() -> set[str]:
    from tactile_tune.search_spaces.glove_grid import study_names

    return set(study_names())


def _print_summary(out) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    if out.summary:
        table = Table(
            title=f"sweep {out.name}: mean ±95% CI half-width (full tables on the parent run)",
            caption=out.caption or None,
        )
        for col in out.columns:
            table.add_column(col)
        for row in out.summary:
            table.add_row(*row)
        console.print(table)
    if out.raced:
        click.echo(f"{out.finished} trials finished, {len(out.failed)} failed; the racing ended: {out.raced}.")
    else:
        click.echo(f"{out.finished} of {out.total} trials finished, {len(out.failed)} failed.")
    for key, msg in out.failed.items():
        click.echo(f"  FAILED {key}: {msg}")
    if out.write_errors:
        click.echo(f"warning: {len(out.write_errors)} MLflow writes failed, the first: {out.write_errors[0]}", err=True)
    from tactile_tune.tracking.store import redact, resolve_uri

    shown = redact(out.tracking_uri)  # a password in the URI is not echoed
    flag = "" if out.tracking_uri == resolve_uri(None) else f" --tracking-uri {shown}"
    ui = shown if out.tracking_uri.startswith("http") else f"tactile-tune ui{flag}"
    click.echo(f"Browse the runs: {ui}\nReport: tactile-tune report {out.space} --sweep {out.name}{flag}")


@main.command()
@click.argument("name")
@click.option("--tracking-uri", help="MLflow tracking URI (default sqlite:///mlflow.db here)")
def status(name, tracking_uri):
    """Trials finished / running / errored / pending of the sweep NAME, from the record."""
    from tactile_tune.reports.record import sweep_status

    st = sweep_status(tracking_uri, name)
    click.echo(f"sweep {name} ({st['space']}, {st['profile']} profile, data: {st['data']}): {st['state']}")
    click.echo(
        f"  {st['finished']} finished, {st['running']} running or interrupted, "
        f"{st['failed']} errored, {st['pending']} pending, of {st['total']} trials"
    )
    for key, err in st["errors"].items():
        click.echo(f"  errored {key}: {err}")


@main.command()
@click.argument("space")
@click.option("--sweep", help="sweep name (default: the latest sweep of SPACE)")
@click.option("--format", "fmt", type=click.Choice(["md", "html", "csv"]), default="md", show_default=True)
@click.option("--out", type=click.Path(path_type=Path), help="folder to write to (default: reports/<sweep>)")
@click.option("--tracking-uri", help="MLflow tracking URI (default sqlite:///mlflow.db here)")
@click.option(
    "--log/--no-log",
    default=True,
    show_default=True,
    help="also log the report on the sweep's parent run, under report/",
)
def report(space, sweep, fmt, out, tracking_uri, log):
    """The paper's tables and figures for a sweep of SPACE, from its MLflow record."""
    from tactile_tune.reports import log_report, render
    from tactile_tune.reports.console import print_summary
    from tactile_tune.reports.document import status_line
    from tactile_tune.reports.record import open_sweep
    from tactile_tune.search_spaces.registry import get_space

    get_space(space)
    with open_sweep(tracking_uri, sweep, space) as rec:
        # The sweep's name comes from the store: made safe before it names a folder.
        out = out or Path("reports") / (re.sub(r"[^A-Za-z0-9._-]", "_", rec.name).lstrip(".") or "sweep")
        paths, summary = render(rec, out, (fmt,))
        status = status_line(rec)
        if status:
            click.echo(status)
        print_summary(rec.space, f"sweep {rec.name}: mean ±95% CI half-width", summary)
        for path in paths:
            click.echo(f"report: {path}" + (f" ({len(list(path.glob('*.csv')))} tables)" if path.is_dir() else ""))
        if log:
            why = log_report(rec, out)
            click.echo(
                f"logged on parent run {rec.parent.info.run_id} under report/"
                if why is None
                else f"not logged on the parent run: {why}"
            )


@main.command()
@click.argument("sweep_a")
@click.argument("sweep_b")
@click.option("--tracking-uri", help="MLflow tracking URI (default sqlite:///mlflow.db here)")
def compare(sweep_a, sweep_b, tracking_uri):
    """Two sweeps side by side: means with 95% CIs, the difference, and whether it is resolved."""
    from rich.console import Console
    from rich.table import Table

    from tactile_tune.reports.compare import cell, label
    from tactile_tune.reports.compare import compare as compare_records
    from tactile_tune.reports.record import open_sweep

    with open_sweep(tracking_uri, sweep_a) as a, open_sweep(tracking_uri, sweep_b) as b:
        cmp = compare_records(a, b)
    table = Table(title=f"{sweep_a} (A) vs {sweep_b} (B): accuracy %, mean [95% CI]")
    for col in ("configuration", "metric", "A", "B", "B − A", "resolved?"):
        table.add_column(col)
    for (key, metric, sa, sb), verdict in zip(cmp.rows, cmp.verdicts):
        diff = "—" if sa["n"] == 0 or sb["n"] == 0 else f"{100 * (sb['mean'] - sa['mean']):+.1f}"
        table.add_row(label(cmp.key_names, key), metric.removeprefix("test_"), cell(sa), cell(sb), diff, verdict)
    Console().print(table)
    for what, keys in (("only in A", cmp.only_a), ("only in B", cmp.only_b)):
        if keys:
            click.echo(f"{what}: " + "; ".join(label(cmp.key_names, k) for k in keys))
    for note in cmp.notes:
        click.echo(f"note: {note}")
    if not cmp.rows:
        raise InputError(f"sweeps {sweep_a} and {sweep_b} share no finished configuration")


@main.command()
@click.option("--port", type=click.IntRange(1, 65535), default=5000, show_default=True)
@click.option("--host", default="127.0.0.1", show_default=True, help="address to listen on")
@click.option("--tracking-uri", help="MLflow tracking URI (default sqlite:///mlflow.db here)")
def ui(port, host, tracking_uri):
    """The MLflow UI on the project's store (a free port if PORT is taken)."""
    from tactile_tune.ui import serve

    serve(tracking_uri, host, port)


@main.command()
@click.argument("run_id")
@click.option("--tracking-uri", help="MLflow tracking URI (default sqlite:///mlflow.db here)")
@click.option("--data", type=click.Path(path_type=Path), help="the real data file the run used")
@click.option(
    "--tolerance",
    type=click.FloatRange(0, 1),
    default=1e-6,
    show_default=True,
    help="largest accepted difference per metric (fractions)",
)
def rerun(run_id, tracking_uri, data, tolerance):
    """Run one recorded trial again and check it reproduces its logged metrics."""
    from tactile_tune.orchestrator.rerun import rerun as rerun_trial

    out = rerun_trial(run_id, tracking_uri, data, tolerance, Path.cwd() / ".tactile_tune")
    for metric, was, now in out.rows:
        flag = "" if abs(was - now) <= tolerance else "   <-- differs"
        click.echo(f"  {metric:24s} recorded {was:.6g}  rerun {now:.6g}{flag}")
    if out.reproduced:
        click.echo(f"reproduced: {out.run_name}, {len(out.rows)} metrics within {tolerance:g}")
    else:
        click.echo(f"NOT reproduced: {out.run_name}, beyond {tolerance:g}")
        sys.exit(1)


@main.command("list")
def list_() -> None:
    """Search spaces, studies, models, profiles and methods."""
    from tactile_tune.methods.registry import method_names
    from tactile_tune.models.registry import model_names
    from tactile_tune.search_spaces.nshot_search import knobs_of, searchable_methods
    from tactile_tune.search_spaces.registry import all_spaces

    for sp in all_spaces().values():
        click.echo(f"search space {sp.name}: {sp.summary}")
        click.echo(f"  studies:  {', '.join(sp.studies())}")
        for p in sp.profiles().values():
            click.echo(f"  profile {p.name:6s} {p.description}")
    click.echo(f"models: {', '.join(model_names())}")
    click.echo(f"n-shot methods: {', '.join(method_names())}")
    click.echo(
        "  knobs for nshot --search optuna --set method=NAME: "
        + "; ".join(f"{m} ({', '.join(knobs_of(m))})" for m in searchable_methods())
    )


if __name__ == "__main__":
    entry()
