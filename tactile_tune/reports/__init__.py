"""Reports: the papers' tables and figures, built from a sweep's MLflow record alone."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from tactile_tune.errors import InputError
from tactile_tune.reports.document import FORMATS
from tactile_tune.reports.folder import ReportFolder
from tactile_tune.reports.record import SweepRecord, record_of


def builder(space: str):
    """The space's report builder (its ``Space.report``), from the registry of spaces."""
    from tactile_tune.search_spaces.registry import all_spaces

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
    alone.  Nothing is written, deleted or read through a symbolic link inside ``out``
    (``reports/folder.py``).  The report is built in a temporary folder and moved in at the
    end, so a failure leaves ``out`` as it was.
    """
    previous = owned_files(out)
    with tempfile.TemporaryDirectory(prefix="tactile-tune-report-") as d:
        tmp = Path(d)
        report, summary = builder(rec.space)(rec, tmp)
        names = [report.write(tmp, f).name for f in formats]
        files = sorted(p.relative_to(tmp).as_posix() for p in tmp.rglob("*") if p.is_file())
        # Of our earlier report, the files this one rewrites and those in the folders it
        # writes (images/, tables/) go; another format's document (report.md beside a new
        # report.html) stays.
        folders = {Path(f).parts[0] for f in files if len(Path(f).parts) > 1}
        stale = [f for f in previous if f in files or Path(f).parts[0] in folders]
        kept = [f for f in previous if f not in stale]
        try:
            out.mkdir(parents=True, exist_ok=True)
            with ReportFolder(out) as folder:
                # Every path of ours and every one touched, checked before any is changed: a
                # link among them (kept ones too, which a rewrite logs again) refuses the folder.
                for rel in dict.fromkeys((*previous, *files, MARKER)):
                    if folder.kind(rel) != "missing" and rel not in previous and rel != MARKER:
                        raise InputError(
                            f"--out {out} already holds {rel}, which tactile-tune did not write; "
                            "give a new or empty folder"
                        )
                for rel in stale:
                    folder.unlink(rel)
                _prune(folder, stale)
                for rel in files:
                    folder.write(rel, (tmp / rel).read_bytes())
                record = {"sweep": rec.name, "parent_run": rec.parent.info.run_id, "files": sorted({*kept, *files})}
                folder.write(MARKER, json.dumps(record, indent=1).encode())
        except OSError as e:
            raise InputError(f"cannot write the report to {out}: {e.strerror or e}") from None
    return [out / n for n in names], summary


def owned_files(out: Path) -> list[str]:
    """The files an earlier report of ours wrote in ``out``: [] for a new or empty folder.

    Raises InputError for a folder that holds anything else, or whose marker is unreadable
    or a link: the tool never replaces or uploads what it cannot prove it wrote.
    """
    if not os.path.lexists(out):
        return []
    with ReportFolder(out) as folder:
        try:
            if not folder.names():
                return []
            if folder.kind(MARKER) == "missing":
                raise InputError(
                    f"--out {out} is not empty and holds no report of tactile-tune's (no {MARKER}); "
                    "give a new or empty folder"
                )
            text = folder.read(MARKER)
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


def _prune(folder: ReportFolder, files: list[str]) -> None:
    """Remove the folders our earlier files left empty (never ``out`` itself)."""
    dirs = {parent for f in files for parent in Path(f).parents if parent != Path(".")}
    for rel in sorted(dirs, key=lambda p: -len(p.parts)):
        folder.remove_empty_dir(rel.as_posix())  # not empty: something else is in it, kept


def publish(rec: SweepRecord) -> list[tuple]:
    """The end of a sweep (through ``publish_sweep``): the report
    in every format, logged under ``report/`` on the parent run, after what the space records
    at a sweep's end (``Space.finish``).  Returns the console summary rows."""
    from tactile_tune.search_spaces.registry import all_spaces

    space = all_spaces().get(rec.space)
    if space is not None and space.finish is not None:
        space.finish(rec)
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
    """The report's own files (its marker's list) under ``report/``, nothing else of ``out``.
    Each is read without following a link and uploaded from a private copy, so a file swapped
    for a link to a secret is refused, not sent."""
    files = owned_files(out)
    with tempfile.TemporaryDirectory(prefix="tactile-tune-upload-") as d, ReportFolder(out) as folder:
        for rel in files:
            copy = Path(d) / rel
            copy.parent.mkdir(parents=True, exist_ok=True)
            copy.write_bytes(folder.read(rel))
        for rel in files:
            rec.client.log_artifact(rec.parent.info.run_id, str(Path(d) / rel), str(Path("report") / Path(rel).parent))
