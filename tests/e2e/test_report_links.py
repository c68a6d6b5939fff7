"""Reports never write, delete or upload through a symbolic link in their folder: a linked
``images/``, a kept ``report.md`` swapped for a link to a secret, and a dangling link where the
report would write. Each is refused in one line, exit 2, with nothing changed inside or outside
``--out`` and nothing uploaded. A real smoke sweep on the session's Ray records a real sqlite
store; the links are real links; the report is the real CLI."""

import os
import shutil
import tempfile
from pathlib import Path

import pytest
from click.testing import CliRunner
from mlflow.tracking import MlflowClient

from tactile_tune.cli import main

LINKED = "a symbolic link; tactile-tune writes, deletes and uploads nothing through a link"


@pytest.fixture(scope="module")
def store(tmp_path_factory, ray_address, data_cache):
    d = tmp_path_factory.mktemp("report-links")
    (d / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    args = ["run", "nshot", "--profile", "smoke", "--study", "transfer", "--methods", "NN,OL-mean", "--name", "links"]
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(d)
        r = CliRunner().invoke(main, args, catch_exceptions=False)
    assert r.exit_code == 0, r.output
    return d


def _report(store, out, *args):
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(store)
        return CliRunner().invoke(main, ["report", "nshot", "--out", str(out), *args])


def _snapshot(folder: Path) -> dict:
    """Every entry under ``folder``, links not followed: path -> (kind, bytes or target)."""
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_symlink():
            out[str(p.relative_to(folder))] = ("link", os.readlink(p))
        elif p.is_file():
            out[str(p.relative_to(folder))] = ("file", p.read_bytes(), p.stat().st_mtime_ns)
    return out


def _logged(client, run_id, dest) -> dict:
    """The parent run's report artifacts: path under report/ -> bytes."""
    dest.mkdir()
    root = Path(client.download_artifacts(run_id, "report", str(dest)))
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def _refused(r, out, rel):
    assert r.exit_code == 2, (r.output, r.exception)
    assert r.stderr == f"error: --out {out} holds {rel}, {LINKED}: remove it, or give a new or empty folder\n"


def test_a_linked_images_folder_is_neither_written_nor_emptied(store, tmp_path):
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    assert _report(store, out, "--no-log").exit_code == 0
    images = sorted(p.name for p in (out / "images").iterdir())
    assert images, "the report has images to rewrite"
    # images/ becomes a link to another folder holding files of the same names, and one more.
    shutil.move(out / "images", elsewhere)
    (elsewhere / "victim.png").write_bytes(b"not the report's")
    (out / "images").symlink_to(elsewhere, target_is_directory=True)
    before, inside = _snapshot(elsewhere), _snapshot(out)
    _refused(_report(store, out, "--no-log"), out, "images")
    assert _snapshot(elsewhere) == before and _snapshot(out) == inside


def test_a_kept_report_linked_to_a_secret_is_not_uploaded(store, tmp_path):
    out, secret = tmp_path / "out", tmp_path / "secret.txt"
    secret.write_text("the user's password\n")
    assert _report(store, out, "--no-log").exit_code == 0  # report.md, ours, kept beside tables/
    (out / "report.md").unlink()
    (out / "report.md").symlink_to(secret)
    inside = _snapshot(out)
    client = MlflowClient(f"sqlite:///{store / 'mlflow.db'}")
    (parent,) = client.search_runs(
        [client.get_experiment_by_name("nshot").experiment_id], "tags.`tactile_tune.role` = 'sweep'"
    )
    before = _logged(client, parent.info.run_id, tmp_path / "before")
    _refused(_report(store, out, "--format", "csv"), out, "report.md")
    assert _snapshot(out) == inside
    after = _logged(client, parent.info.run_id, tmp_path / "after")
    assert secret.read_bytes() not in after.values()
    assert after == before  # the refused csv report logged nothing, not even its tables


@pytest.mark.parametrize("where", ["report.md", "images"])
def test_a_dangling_link_is_not_written_through(store, tmp_path, monkeypatch, where):
    # The report is built on another file system (/dev/shm, a tmpfs, as /tmp often is), so
    # putting it in place cannot be a rename: a copy that followed the link wrote outside.
    monkeypatch.setattr(tempfile, "tempdir", tempfile.mkdtemp(dir="/dev/shm"))
    out, outside = tmp_path / "out", tmp_path / "outside"
    outside.mkdir()  # the link dangles into a folder that exists: a write through it would land
    assert _report(store, out, "--format", "html", "--no-log").exit_code == 0
    if where == "images":
        shutil.rmtree(out / "images")
    (out / where).symlink_to(outside / "planted", target_is_directory=where == "images")
    inside = _snapshot(out)
    _refused(_report(store, out, "--format", "md", "--no-log"), out, where)
    assert list(outside.iterdir()) == [] and _snapshot(out) == inside
    shutil.rmtree(tempfile.tempdir)
