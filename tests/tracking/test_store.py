"""The tracking store's checks: what is not an MLflow store, unreachable, or not writable, in one line."""

import os
import socket
import sqlite3
import sys
import threading
from http.server import BaseHTTPRequestHandler, HTTPServer

import pytest

from tactile_tune.errors import InputError
from tactile_tune.tracking.store import check_reachable, open_store, redact, resolve_uri, without_credentials


def _sqlite(path, *tables):
    con = sqlite3.connect(path)
    for t in tables:
        con.execute(f"CREATE TABLE {t} (x)")
    con.commit()
    con.close()
    return path.read_bytes()


@pytest.mark.parametrize("content", [b"some notes, not a database\n", os.urandom(4096)], ids=["text", "random"])
def test_a_file_that_is_not_sqlite_is_refused_for_reading_and_writing(tmp_path, content):
    db = tmp_path / "mlflow.db"
    db.write_bytes(content)
    for read_only in (True, False):
        with pytest.raises(InputError, match=f"^{db} is not an MLflow sqlite store: file is not a database$"):
            check_reachable(f"sqlite:///{db}", read_only=read_only)
    assert db.read_bytes() == content and os.listdir(tmp_path) == ["mlflow.db"]


def test_another_programs_sqlite_file_is_refused_and_left_byte_identical(tmp_path):
    db = tmp_path / "mlflow.db"
    before = _sqlite(db, "notes")
    with pytest.raises(InputError, match="is not an MLflow sqlite store: its tables are notes"):
        open_store(f"sqlite:///{db}")  # status, report, compare, ui, rerun
    with pytest.raises(InputError, match="its tables are notes"):
        check_reachable(f"sqlite:///{db}")  # run: MLflow would add its tables to it
    assert db.read_bytes() == before and os.listdir(tmp_path) == ["mlflow.db"]


def test_mlflows_tables_pass_and_an_empty_file_is_a_new_store_only_for_run(tmp_path):
    db = tmp_path / "mlflow.db"
    _sqlite(db, "alembic_version", "experiments", "runs", "metrics")
    check_reachable(f"sqlite:///{db}", read_only=True)
    check_reachable(f"sqlite:///{db}")
    empty = tmp_path / "new.db"
    empty.write_bytes(b"")
    check_reachable(f"sqlite:///{empty}")  # MLflow creates its tables in it
    with pytest.raises(InputError, match="new.db is not an MLflow sqlite store: it has no tables"):
        check_reachable(f"sqlite:///{empty}", read_only=True)
    assert empty.read_bytes() == b""


def _unwritable_dir(tmp_path):
    """A folder this process cannot create files in: mode 0o555, or /proc for root (who may write anywhere)."""
    if os.geteuid() == 0:
        return "/proc"
    d = tmp_path / "ro"
    d.mkdir(mode=0o555)
    return str(d)


def test_a_store_in_a_folder_that_cannot_be_written_names_it(tmp_path):
    where = _unwritable_dir(tmp_path)
    with pytest.raises(InputError, match=f"is not writable: cannot create files in {where} "):
        check_reachable(f"sqlite:///{where}/mlflow.db")


@pytest.mark.parametrize(
    "uri, driver, package",
    [
        ("postgresql://u:secret@127.0.0.1:1/db", "psycopg", "psycopg[binary]"),
        ("postgresql+psycopg2://u:secret@127.0.0.1:1/db", "psycopg2", "psycopg2-binary"),
        ("mysql://u:secret@127.0.0.1:1/db", "MySQLdb", "mysqlclient"),
        ("mssql://u:secret@127.0.0.1:1/db", "pyodbc", "pyodbc"),
    ],
)
def test_a_database_uri_without_its_driver_names_the_driver(monkeypatch, uri, driver, package):
    # The test extra installs psycopg; None in sys.modules makes its import fail as a missing one does.
    monkeypatch.setitem(sys.modules, driver, None)
    with pytest.raises(InputError) as e:
        check_reachable(uri)
    assert str(e.value) == (
        f"tracking store {redact(uri)} needs the database driver {driver!r}, which is "
        f"not installed: pip install '{package}'"
    )
    assert "secret" not in str(e.value)


def test_an_unreachable_database_server_is_one_line():
    # The real driver (psycopg, in the test extra) and a real connection to a closed port.
    with pytest.raises(InputError) as e:
        check_reachable("postgresql://u:secret@127.0.0.1:1/db", timeout=2)
    assert str(e.value) == "tracking store postgresql://u:***@127.0.0.1:1/db is unreachable: connection refused"


def test_a_port_that_is_not_postgresql_is_one_line_naming_the_store():
    """Something listens, but it is not PostgreSQL: it closes the connection at once."""
    listener = socket.create_server(("127.0.0.1", 0))

    def serve():
        for _ in range(4):  # psycopg may try more than once (SSL, then plain)
            try:
                conn, _ = listener.accept()
            except OSError:
                return
            conn.sendall(b"HTTP/1.0 400 Bad Request\r\n\r\n")
            conn.close()

    threading.Thread(target=serve, daemon=True).start()
    port = listener.getsockname()[1]
    try:
        with pytest.raises(InputError) as e:
            check_reachable(f"postgresql://u:secret@127.0.0.1:{port}/db", timeout=5)
    finally:
        listener.close()
    msg = str(e.value)
    assert msg.startswith(f"tracking store postgresql://u:***@127.0.0.1:{port}/db cannot be opened: "), msg
    assert "\n" not in msg and "secret" not in msg


def test_passwords_are_redacted():
    assert redact("http://user:secret@127.0.0.1:9") == "http://user:***@127.0.0.1:9"
    assert redact("postgresql+psycopg2://u:p%40ss@h:5/db") == "postgresql+psycopg2://u:***@h:5/db"
    # A user part with no password may be a token: hidden whole.
    assert redact("https://ghp_t0ken@h:9/x") == "https://***@h:9/x"
    # A password with '@' or '/' in it, as typed: hidden whole, the host left readable.
    assert redact("http://user:p@ss@127.0.0.1:9") == "http://user:***@127.0.0.1:9"
    assert redact("http://user:pa/ss@127.0.0.1:9") == "http://user:***@127.0.0.1:9"
    for kept in ("http://h:9", "http://h:9/a:b@c", "sqlite:////tmp/a:b@c.db"):
        assert redact(kept) == kept
    with pytest.raises(InputError) as e:
        check_reachable("http://user:secret@127.0.0.1:1", timeout=2)
    assert "http://user:***@127.0.0.1:1 is unreachable" in str(e.value) and "secret" not in str(e.value)


def test_a_server_with_credentials_in_its_uri_is_reached():
    class Health(BaseHTTPRequestHandler):
        def do_GET(self):
            self.send_response(200 if self.path == "/health" else 404)
            self.end_headers()

        def log_message(self, *args):
            pass

    server = HTTPServer(("127.0.0.1", 0), Health)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        check_reachable(f"http://user:secret@127.0.0.1:{server.server_port}")
    finally:
        server.shutdown()
        server.server_close()


def test_a_port_that_accepts_and_never_answers_is_given_up_on():
    """libpq's connect_timeout: without it the login would wait as long as the server stays silent."""
    listener = socket.create_server(("127.0.0.1", 0))
    port = listener.getsockname()[1]
    try:
        with pytest.raises(InputError) as e:
            check_reachable(f"postgresql://u:secret@127.0.0.1:{port}/db", timeout=1)
    finally:
        listener.close()
    assert str(e.value).startswith(f"tracking store postgresql://u:***@127.0.0.1:{port}/db cannot be opened: ")
    assert "timeout" in str(e.value)


@pytest.mark.parametrize(
    "uri", ["http://user:pa/ss@127.0.0.1:1", "http://user:p@ss@127.0.0.1:1", "postgresql://u:a/b@127.0.0.1:1/db"]
)
def test_a_password_with_a_slash_or_an_at_is_one_line_without_the_password(uri):
    """urllib read such a URI's host into the password: a traceback (http.client.InvalidURL)
    that showed part of it, or a message with the rest of it."""
    with pytest.raises(InputError) as e:
        check_reachable(resolve_uri(uri), timeout=2)
    msg = str(e.value)
    assert "\n" not in msg and "pa/ss" not in msg and "ss@" not in msg and "a/b" not in msg, msg
    assert "has a '/' or '@' in its user part: write them as %2F and %40" in msg, msg
    assert msg.startswith(f"tracking URI {uri.split(':')[0]}://u"), msg


def test_a_token_as_the_user_part_is_not_shown():
    with pytest.raises(InputError) as e:
        check_reachable(resolve_uri("http://s3cr3t-t0ken@127.0.0.1:1"), timeout=2)
    assert "s3cr3t" not in str(e.value) and "http://***@127.0.0.1:1 is unreachable" in str(e.value)


def test_credentials_are_left_out_of_what_is_written():
    assert without_credentials("http://user:secret@h:9/x") == "http://h:9/x"
    assert without_credentials("https://t0ken@h") == "https://h"
    assert without_credentials("http://user:pa/ss@h:9") == "http://h:9"
    assert without_credentials("sqlite:////tmp/a:b@c.db") == "sqlite:////tmp/a:b@c.db"
