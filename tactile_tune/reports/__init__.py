"""Reports: the papers' tables and figures, built from a sweep's MLflow record alone."""

from __future__ import annotations

import contextlib
import json
import shutil
import tempfile
from pathlib import Path

from tactile_tune.errors import InputError
from tactile_tune.files import atomic_write
from tactile_tune.reports.document import FORMATS
from tactile_tune.reports.record import SweepRecord, record_of


def builder(space: str):
    """The space's report builder (its ``Space.report``), from the registry of spaces."""
    from tactile_tune.orchestrator.spaces import all_spaces

    spaces = all_spaces()
    if space not in spaces:
        raise InputError(f"no report for search space {space!r}; known: {', '.join(spaces)}")
    return spaces[space].report


MARKER = ".tactile-tune-report"  # in a report folder: the sweep and the files we wrote


def render(rec: SweepRecord, out: Path, formats=FORMATS) -> tuple[list[Path], list[tuple]]:
    """Write the sweep's report into ``out`` in each format; return the paths and the
    console summary rows.

    ``out`` must be new, empty, or a folder an earlier report of ours wrote (its marker
    lists the files it wrote).  Only those files are replaced; anything else in it is left
    alone.  The report is built in a temporary folder and moved in at the end, so a failure
    leaves ``out`` as it was.
    """
    previous = owned_files(out)
    with tempfile.TemporaryDirectory(prefix="tactile-tune-report-") as d:
        tmp = Path(d)
        report, summary = builder(rec.space)(rec, tmp)
        names = [report.write(tmp, f).name for f in formats]
        files = sorted(str(p.relative_to(tmp)) for p in tmp.rglob("*") if p.is_file())
        clash = [f for f in files if (out / f).exists() and f not in previous]
        if clash:
            raise InputError(
                f"--out {out} already holds {clash[0]}, which tactile-tune did not write; give a new or empty folder"
            )
        # Of our earlier report, the files this one rewrites and those in the folders it
        # writes (images/, tables/) go; another format's document (report.md beside a new
        # report.html) stays.
        folders = {Path(f).parts[0] for f in files if len(Path(f).parts) > 1}
        stale = [f for f in previous if f in files or Path(f).parts[0] in folders]
        kept = [f for f in previous if f not in stale]
        try:
            out.mkdir(parents=True, exist_ok=True)
            for rel in stale:
                (out / rel).unlink(missing_ok=True)
            _prune(out, stale)
            for rel in files:
                (out / rel).parent.mkdir(parents=True, exist_ok=True)
                shutil.move(str(tmp / rel), str(out / rel))
            text = json.dumps(
                {"sweep": rec.name, "parent_run": rec.parent.info.run_id, "files": sorted({*kept, *files})}, indent=1
            ).encode()
            atomic_write(out / MARKER, lambda f: f.write(text))
        except OSError as e:
            raise InputError(f"cannot write the report to {out}: {e.strerror or e}") from None
    return [out / n for n in names], summary


def owned_files(out: Path) -> list[str]:
    """The files an earlier report of ours wrote in ``out``: [] for a new or empty folder.

    Raises InputError for a folder that holds anything else, or whose marker is unreadable:
    the tool never replaces or uploads what it cannot prove it wrote.
    """
    if not out.exists():
        return []
    if not out.is_dir():
        raise InputError(f"--out {out} exists and is not a folder")
    try:
        if not any(out.iterdir()):
            return []
        text = (out / MARKER).read_text()
    except FileNotFoundError:
        raise InputError(
            f"--out {out} is not empty and holds no report of tactile-tune's (no {MARKER}); give a new or empty folder"
        ) from None
    except OSError as e:
        raise InputError(f"cannot read --out {out}: {e.strerror or e}") from None
    try:
        files = json.loads(text)["files"]
        ok = isinstance(files, list) and all(
            isinstance(f, str) and f and not Path(f).is_absolute() and ".." not in Path(f).parts for f in files
        )
    except (ValueError, KeyError, TypeError):
        ok = False
    if not ok:
        raise InputError(f"{out / MARKER} is corrupt; give a new or empty folder")
    return files


def _prune(out: Path, files: list[str]) -> None:
    """Remove the folders our earlier files left empty (never ``out`` itself)."""
    dirs = {parent for f in files for parent in Path(f).parents if parent != Path(".")}
    for rel in sorted(dirs, key=lambda p: -len(p.parts)):
        with contextlib.suppress(OSError):  # not empty: something else is in it, keep it
            (out / rel).rmdir()


def publish(rec: SweepRecord) -> list[tuple]:
    """The end of a sweep (through ``publish_sweep``): the report
    in every format, logged under ``report/`` on the parent run.  Returns the console summary rows."""
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "report"
        _, summary = render(rec, out)
        _upload(rec, out)
    return summary


def publish_sweep(uri: str, client, parent_id: str) -> list[tuple]:
    """``publish`` of a live sweep's record: the hook the CLI hands the sweep (``RunOptions.publish``).
    The record is closed however the report ends: on an HTTP store it downloaded artifacts."""
    with record_of(uri, client, parent_id) as rec:
        return publish(rec)


def log_report(rec: SweepRecord, out: Path) -> str | None:
    """Log a report written by ``tactile-tune report`` on the parent run; None when done,
    else why not (a copied store's artifact folder is not where the record says)."""
    if rec.relocated(rec.parent):
        return "the store was copied from elsewhere, its parent run's artifact folder is not writable here"
    try:
        _upload(rec, out)
    except Exception as e:
        return str(e).splitlines()[0][:200]
    return None


def _upload(rec: SweepRecord, out: Path) -> None:
    """The report's own files (its marker's list) under ``report/``, nothing else of ``out``."""
    for rel in owned_files(out):
        rec.client.log_artifact(rec.parent.info.run_id, str(out / rel), str(Path("report") / Path(rel).parent))
