"""reports/folder.py on real files and real symbolic links: nothing is written, read or deleted
through a link inside the folder; the e2e tests run the whole report."""

import os

import pytest

from tactile_tune.errors import InputError
from tactile_tune.reports.folder import ReportFolder


def test_write_read_and_remove_inside_the_folder(tmp_path):
    with ReportFolder(tmp_path) as f:
        f.write("images/a.png", b"png")
        f.write("report.md", b"one")
        f.write("report.md", b"two")  # replaced by a rename: no temporary file is left
        assert sorted(f.names()) == ["images", "report.md"]
        assert f.read("report.md") == b"two" and f.kind("report.md") == "file"
        assert f.kind("images") == "other" and f.kind("none.md") == "missing"
        assert f.kind("gone/x.png") == "missing"
        f.unlink("images/a.png")
        f.unlink("images/a.png")  # already gone: nothing to do
        f.remove_empty_dir("images")
    assert sorted(os.listdir(tmp_path)) == ["report.md"]


def test_a_folder_that_holds_something_else_is_kept(tmp_path):
    (tmp_path / "images").mkdir()
    (tmp_path / "images" / "yours.png").write_bytes(b"x")
    with ReportFolder(tmp_path) as f:
        f.remove_empty_dir("images")
    assert (tmp_path / "images" / "yours.png").read_bytes() == b"x"


def test_links_are_refused_not_followed(tmp_path):
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (elsewhere / "a.png").write_bytes(b"theirs")
    (out / "images").symlink_to(elsewhere, target_is_directory=True)
    (out / "report.md").symlink_to(elsewhere / "a.png")
    (out / "dangling.md").symlink_to(tmp_path / "nowhere")
    with ReportFolder(out) as f:
        for rel in ("images", "report.md", "dangling.md"):
            with pytest.raises(InputError, match=f"holds {rel}, a symbolic link"):
                f.kind(rel)
        with pytest.raises(InputError, match="holds images, a symbolic link"):
            f.write("images/a.png", b"ours")
        with pytest.raises(InputError, match="holds report.md, a symbolic link"):
            f.read("report.md")
        with pytest.raises(InputError, match="holds images, a symbolic link"):
            f.unlink("images/a.png")
        f.write("dangling.md", b"ours")  # a rename replaces the link itself, never its target
    assert (elsewhere / "a.png").read_bytes() == b"theirs"
    assert not (tmp_path / "nowhere").exists()
    assert not (out / "dangling.md").is_symlink() and (out / "dangling.md").read_bytes() == b"ours"


@pytest.mark.parametrize("rel", ["../x.md", "/etc/passwd", ""])
def test_paths_outside_the_folder_are_refused(tmp_path, rel):
    with ReportFolder(tmp_path) as f, pytest.raises(InputError, match="is not a path inside the folder"):
        f.write(rel, b"x")


def test_a_file_given_as_the_folder_is_one_line(tmp_path):
    (tmp_path / "out").write_text("a file")
    with pytest.raises(InputError, match="exists and is not a folder"):
        ReportFolder(tmp_path / "out")
