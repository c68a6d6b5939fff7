"""A sweep as MLflow recorded it: the parent run, its child runs, their artifacts.

Everything that reads results (reports, ``compare``, ``status``) goes through
this, so it needs nothing but the MLflow store: no Ray state, no data cache.
A sqlite store copied to another folder or machine keeps working: artifact
paths recorded as absolute local paths are looked up again under the
``mlruns/`` folder beside the copied database.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote, urlparse

from mlflow.tracking import MlflowClient

from tactile_tune.errors import InputError
from tactile_tune.tracking.store import FAILED, FINISHED, TAG, children, open_store, redact, sqlite_path

# The outcomes of a finished run that has no usable result (mlflow_callback tags them).
NO_RESULT = ("crashed", "diverged", "stopped")


def usable(run) -> bool:
    """A finished run with a result to count: not crashed, not diverged, not stopped early."""
    return run.info.status == FINISHED and run.data.tags.get(f"{TAG}outcome") not in NO_RESULT


@dataclass
class SweepRecord:
    uri: str
    client: MlflowClient
    exp_id: str
    exp_name: str
    parent: object  # mlflow Run of the sweep
    runs: list = field(default_factory=list)  # its child runs, one per trial
    _tmp: Path | None = None
    _planned: int = field(default=0, init=False, repr=False)

    # -- what the sweep is ---------------------------------------------------
    @property
    def name(self) -> str:
        return self.parent.data.tags.get(f"{TAG}sweep", self.parent.info.run_name)

    def tag(self, key: str, default: str = "?") -> str:
        return self.parent.data.tags.get(f"{TAG}{key}", default)

    @property
    def space(self) -> str:
        return self.tag("space", self.exp_name)

    @property
    def synthetic(self) -> bool:
        return self.tag("data") == "synthetic"

    @property
    def total(self) -> int:
        """The trials the sweep planned (``trials`` tag; a record without one: the runs it has)."""
        return self._planned

    def __post_init__(self):
        # Checked as the record is opened, before a report writes anything: a hand-edited or
        # damaged count is named, not a ValueError from deep in a table.
        raw = self.tag("trials", str(len(self.runs)))
        if not (raw.isascii() and raw.isdigit()):
            raise InputError(f"sweep {self.name}'s record is damaged: its tag {TAG}trials is {raw!r}, not a count")
        self._planned = int(raw)

    @property
    def finished(self) -> list:
        """Finished child runs with a usable result (not crashed, not diverged)."""
        return [r for r in self.runs if usable(r)]

    def counts(self) -> dict[str, int]:
        fin = sum(r.info.status == FINISHED for r in self.runs)
        failed = sum(r.info.status == FAILED for r in self.runs)
        return {
            "finished": fin,
            "failed": failed,
            "running": len(self.runs) - fin - failed,
            "pending": max(0, self.total - len(self.runs)),
            "total": self.total,
        }

    @property
    def state(self) -> str:
        return self.tag("state", self.parent.info.status.lower())

    # -- artifacts -----------------------------------------------------------
    def artifact(self, run, path: str) -> Path:
        """A local path to one artifact of a run, downloading only when it is remote."""
        base = self._local_root(run)
        if base is not None:
            p = base / path
            if not p.exists():
                raise InputError(f"run {run.info.run_id} has no artifact {path!r}")
            return p
        if self._tmp is None:
            self._tmp = Path(tempfile.mkdtemp(prefix="tactile-tune-report-"))
        try:
            return Path(self.client.download_artifacts(run.info.run_id, path, str(self._tmp)))
        except Exception as e:
            raise InputError(
                f"cannot read artifact {path!r} of run {run.info.run_id}: {str(e).splitlines()[0][:200]}"
            ) from None

    def relocated(self, run) -> bool:
        """True when the run's local artifact folder is found only under the copied store."""
        root = self._local_root(run)
        return root is not None and root != Path(unquote(urlparse(run.info.artifact_uri).path))

    def _local_root(self, run) -> Path | None:
        uri = run.info.artifact_uri or ""
        parsed = urlparse(uri)
        if parsed.scheme not in ("", "file"):
            return None
        root = Path(unquote(parsed.path))
        if root.exists():
            return root
        db = sqlite_path(self.uri)
        if db is not None and "mlruns" in root.parts:  # the store was copied elsewhere
            i = len(root.parts) - 1 - root.parts[::-1].index("mlruns")
            moved = db.parent.joinpath(*root.parts[i:])
            if moved.exists():
                return moved
        return None

    def close(self) -> None:
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def record_of(uri: str, client: MlflowClient, parent_id: str) -> SweepRecord:
    """The record of a sweep whose parent run is known (the end of a live sweep)."""
    parent = client.get_run(parent_id)
    exp_id = parent.info.experiment_id
    return SweepRecord(
        uri, client, exp_id, client.get_experiment(exp_id).name, parent, children(client, exp_id, parent_id)
    )


def open_sweep(uri: str | None, sweep: str | None = None, space: str | None = None) -> SweepRecord:
    """The sweep named ``sweep`` (in any experiment), or the latest sweep of ``space``."""
    if sweep and any(q in sweep for q in "'\"`"):  # it goes into an MLflow filter string
        raise InputError(f"no sweep named {sweep!r}: a sweep name has no quotes")
    uri, client = open_store(uri)
    filt = f"tags.`{TAG}role` = 'sweep'"
    if sweep:
        filt += f" and tags.`{TAG}sweep` = '{sweep}'"
    if space:
        filt += f" and tags.`{TAG}space` = '{space}'"
    exps = {e.experiment_id: e.name for e in client.search_experiments()}
    found = client.search_runs(list(exps), filt, max_results=1, order_by=["attributes.start_time DESC"]) if exps else []
    if not found:
        what = f"sweep named {sweep!r}" if sweep else "sweep"
        where = f" of {space}" if space else ""
        known = _sweep_names(client, list(exps), space)
        hint = f"; known: {', '.join(known)}" if known else f"; run `tactile-tune run {space or 'glove_grid'}` first"
        raise InputError(f"no {what}{where} in {redact(uri)}{hint}")
    parent = found[0]
    exp_id = parent.info.experiment_id
    return SweepRecord(uri, client, exp_id, exps[exp_id], parent, children(client, exp_id, parent.info.run_id))


def _sweep_names(client, exp_ids, space) -> list[str]:
    if not exp_ids:
        return []
    filt = f"tags.`{TAG}role` = 'sweep'" + (f" and tags.`{TAG}space` = '{space}'" if space else "")
    runs = client.search_runs(exp_ids, filt, max_results=50, order_by=["attributes.start_time DESC"])
    return list(dict.fromkeys(r.data.tags.get(f"{TAG}sweep", r.info.run_name) for r in runs))


def sweep_status(uri: str | None, name: str) -> dict:
    """Counts of a sweep's trials by state, with the errors of failed ones."""
    with open_sweep(uri, name) as rec:
        errors = {
            k.data.tags.get(f"{TAG}trial_key", k.info.run_id): k.data.tags.get(f"{TAG}error", "")
            for k in rec.runs
            if k.info.status == FAILED
        }
    return {
        **rec.counts(),
        "errors": errors,
        "space": rec.space,
        "profile": rec.tag("profile"),
        "data": rec.tag("data"),
        "state": rec.state,
    }
