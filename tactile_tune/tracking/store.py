"""The MLflow store: resolving, checking, and the sweep's parent run."""

from __future__ import annotations

import http.client
import os
import re
import socket
import sqlite3
import tempfile
import urllib.error
import urllib.request
from pathlib import Path
from urllib.parse import urlsplit, urlunsplit

from mlflow.entities import RunStatus
from mlflow.tracking import MlflowClient

from tactile_tune.errors import InputError
from tactile_tune.files import reason

TAG = "tactile_tune."


def resolve_uri(uri: str | None) -> str:
    """``--tracking-uri``, else ``MLFLOW_TRACKING_URI``, else ``sqlite:///mlflow.db`` here."""
    uri = uri or os.environ.get("MLFLOW_TRACKING_URI")
    if not uri:
        return f"sqlite:///{Path.cwd() / 'mlflow.db'}"
    if "://" not in uri:  # a bare path: a file store is deprecated in MLflow 3, use sqlite
        raise InputError(f"tracking URI {redact(uri)!r} has no scheme; use sqlite:///path.db or http://host:port")
    user = _user_part(uri)
    if user is not None and ("/" in user[1] or "@" in user[1]):
        # Read as they are, the host becomes part of the password (urllib's "nonnumeric port").
        env = ", or leave them out and set MLFLOW_TRACKING_USERNAME and MLFLOW_TRACKING_PASSWORD"
        env = env if uri.startswith("http") else ""
        raise InputError(
            f"tracking URI {redact(uri)} has a '/' or '@' in its user part: write them as %2F and %40{env}"
        )
    return uri


def redact(uri: str) -> str:
    """``uri`` with its user part hidden: ``http://user:***@host:9``; a user part without a
    password may be a token, so all of it: ``http://***@host:9``."""
    user = _user_part(uri)
    if user is None:
        return uri
    start, text = user
    shown = text.split(":", 1)[0] + ":***" if ":" in text else "***"
    return uri[:start] + shown + uri[start + len(text) :]


def without_credentials(uri: str) -> str:
    """``uri`` without its user part, for what is written to disk: ``http://host:9``. The
    credentials then come from the command line of each run, or MLflow's environment
    (``MLFLOW_TRACKING_USERNAME``/``MLFLOW_TRACKING_PASSWORD``)."""
    user = _user_part(uri)
    return uri if user is None else uri[: user[0]] + uri[user[0] + len(user[1]) + 1 :]


def _user_part(uri: str) -> tuple[int, str] | None:
    """Where the user part of ``scheme://user:password@host...`` starts, and its text; None
    without one.  A hand-written parse, not urlsplit: a password holding '/' or '@' (not
    written as %2F, %40) is what must be found, and urlsplit reads the host into it."""
    m = _SCHEME.match(uri)
    if m is None:
        return None
    rest = uri[m.end() :]
    authority = rest.split("/", 1)[0]
    if "@" in authority:  # the host follows the last '@': a password may hold one
        return m.end(), authority[: authority.rindex("@")]
    host, colon, port = authority.rpartition(":")
    # An '@' after a '/': a password holding '/' (its text before the '/' is not a port), or
    # a path with an '@' in it (http://host:5000/a@b), which has no user part.
    if "@" in rest and colon and host and not port.isdigit():
        return m.end(), rest[: rest.rindex("@")]
    return None


_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*://")


def check_reachable(uri: str, timeout: float = 3.0, read_only: bool = False) -> None:
    """Fail before any trial starts when the store cannot be used.

    ``read_only``: a command that only reads (status, report, compare, ui) needs an
    existing MLflow store, and must not write to the file it is given.
    """
    if uri.startswith("sqlite:///"):
        _check_sqlite(uri, Path(uri[len("sqlite:///") :]), read_only)
        return
    if uri.startswith(("http://", "https://")):
        _check_server(uri, timeout)
        return
    if uri.startswith(tuple(DB_PORTS)):
        _check_database(uri, timeout, read_only)
        return
    if uri.startswith("databricks"):
        return
    raise InputError(f"unsupported tracking URI {redact(uri)!r}")


# MLflow's own tables: a sqlite file without them is some other program's database.
MLFLOW_TABLES = {"alembic_version", "experiments", "runs"}


def _check_sqlite(uri: str, db: Path, read_only: bool) -> None:
    if db.exists():
        tables = _sqlite_tables(db)
        if (tables or read_only) and not MLFLOW_TABLES <= tables:
            what = f"its tables are {', '.join(sorted(tables)[:5])}" if tables else "it has no tables"
            raise InputError(
                f"{db} is not an MLflow sqlite store: {what} (MLflow's are "
                f"{', '.join(sorted(MLFLOW_TABLES))}); pass --tracking-uri for another store"
            )
    if read_only:
        return
    # Really try (os.access says yes to root everywhere, /proc included), and leave nothing:
    # sqlite writes its journal beside the file.
    try:
        tempfile.TemporaryFile(dir=db.parent).close()
    except OSError as e:
        raise InputError(
            f"tracking store {uri} is not writable: cannot create files in {db.parent} ({reason(e)})"
        ) from None
    if db.exists():
        try:
            open(db, "r+b").close()  # opened for writing, nothing written
        except OSError as e:
            raise InputError(
                f"tracking store {uri} is not writable: cannot open {db} for writing ({reason(e)})"
            ) from None


def _sqlite_tables(db: Path) -> set[str]:
    """The table names of a sqlite file, read without writing to it (not even creating it)."""
    try:
        con = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True)
        try:
            return {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        finally:
            con.close()
    except sqlite3.Error as e:
        raise InputError(f"{db} is not an MLflow sqlite store: {e}") from None


def _check_server(uri: str, timeout: float) -> None:
    try:
        parts = urlsplit(uri.rstrip("/"))
        # urllib would read the user part as the host's name; /health needs no credentials.
        health = parts._replace(netloc=parts.netloc.rpartition("@")[2], path=parts.path + "/health")
        with urllib.request.urlopen(urlunsplit(health), timeout=timeout) as r:
            if r.status == 200:
                return
    except (urllib.error.URLError, OSError, ValueError, http.client.HTTPException) as e:
        raise InputError(f"tracking server {redact(uri)} is unreachable: {getattr(e, 'reason', e)}") from None
    raise InputError(f"tracking server {redact(uri)} did not answer /health with 200")


# MLflow hands these URIs to SQLAlchemy as they are; the default port of each server.
DB_PORTS = {"postgresql": 5432, "mysql": 3306, "mssql": 1433}
# The pip package of a driver module SQLAlchemy picks by default (or from ``+driver``).
DRIVER_PACKAGES = {
    "psycopg": "psycopg[binary]",
    "psycopg2": "psycopg2-binary",
    "MySQLdb": "mysqlclient",
    "pymysql": "PyMySQL",
    "pyodbc": "pyodbc",
    "pymssql": "pymssql",
}


def _check_database(uri: str, timeout: float, read_only: bool) -> None:
    """A database store: its driver installed, its server listening, and a login that works;
    for a command that only reads, MLflow's tables in it (MLflow would create them)."""
    import sqlalchemy
    from sqlalchemy.engine import make_url

    shown = redact(uri)
    try:
        url = make_url(uri)
        dialect = url.get_dialect()
    except (ValueError, sqlalchemy.exc.ArgumentError, sqlalchemy.exc.NoSuchModuleError) as e:
        raise InputError(f"bad tracking URI {shown}: {e}") from None
    try:
        dialect.import_dbapi()
    except ImportError as e:
        module = e.name or str(e)
        raise InputError(
            f"tracking store {shown} needs the database driver {module!r}, which is not "
            f"installed: pip install '{DRIVER_PACKAGES.get(module, module)}'"
        ) from None
    if url.host:  # fail in seconds where the driver would wait minutes for an unreachable host
        try:
            socket.create_connection((url.host, url.port or DB_PORTS[url.get_backend_name()]), timeout=timeout).close()
        except OSError as e:
            raise InputError(f"tracking store {shown} is unreachable: {reason(e)}") from None
    # libpq's own limit on the login too (a port that accepts and never answers): psycopg's and psycopg2's.
    connect_args = {"connect_timeout": max(1, round(timeout))} if url.get_backend_name() == "postgresql" else {}
    engine = sqlalchemy.create_engine(url, connect_args=connect_args)
    try:
        with engine.connect() as con:
            tables = set(sqlalchemy.inspect(con).get_table_names()) if read_only else MLFLOW_TABLES
    except sqlalchemy.exc.SQLAlchemyError as e:
        detail = str(getattr(e, "orig", None) or e).strip().splitlines()[0][:200]
        if url.password:
            detail = detail.replace(url.password, "***")
        raise InputError(f"tracking store {shown} cannot be opened: {detail}") from None
    finally:
        engine.dispose()
    if not MLFLOW_TABLES <= tables:
        what = f"its tables are {', '.join(sorted(tables)[:5])}" if tables else "it has no tables"
        raise InputError(
            f"tracking store {shown} is not an MLflow store: {what} (MLflow's are "
            f"{', '.join(sorted(MLFLOW_TABLES))}); pass --tracking-uri for another store"
        )


# MLflow 3's UI opens an experiment of unknown kind as a GenAI (traces) project;
# this tag makes it open on the training runs.
EXPERIMENT_KIND = ("mlflow.experimentKind", "custom_model_development")


def experiment_id(client: MlflowClient, name: str) -> str:
    exp = client.get_experiment_by_name(name)
    if exp is None:
        return client.create_experiment(name, tags=dict([EXPERIMENT_KIND]))
    if exp.lifecycle_stage == "deleted":
        client.restore_experiment(exp.experiment_id)
    if EXPERIMENT_KIND[0] not in exp.tags:
        client.set_experiment_tag(exp.experiment_id, *EXPERIMENT_KIND)
    return exp.experiment_id


def has_sweep(uri: str, space: str, sweep: str) -> bool:
    """Whether the store holds a sweep of this name, read without creating or changing it."""
    if uri.startswith("sqlite:///") and not Path(uri[len("sqlite:///") :]).exists():
        return False
    client = MlflowClient(uri)
    exp = client.get_experiment_by_name(space)
    return exp is not None and find_parent(client, exp.experiment_id, sweep) is not None


def find_parent(client: MlflowClient, exp_id: str, sweep: str):
    runs = client.search_runs(
        [exp_id],
        f"tags.`{TAG}role` = 'sweep' and tags.`{TAG}sweep` = '{sweep}'",
        max_results=1,
        order_by=["attributes.start_time DESC"],
    )
    return runs[0] if runs else None


def children(client: MlflowClient, exp_id: str, parent_id: str) -> list:
    out, token = [], None
    while True:
        page = client.search_runs(
            [exp_id], f"tags.`mlflow.parentRunId` = '{parent_id}'", max_results=1000, page_token=token
        )
        out.extend(page)
        token = page.token
        if not token:
            return out


def linked(client: MlflowClient, run_id: str, model_id: str) -> bool:
    """Whether the run already names ``model_id`` among its outputs (``log_model`` linked it)."""
    outputs = client.get_run(run_id).outputs
    return any(o.model_id == model_id for o in (outputs.model_outputs if outputs else []))


FINISHED = RunStatus.to_string(RunStatus.FINISHED)
FAILED = RunStatus.to_string(RunStatus.FAILED)
KILLED = RunStatus.to_string(RunStatus.KILLED)


def completed(run) -> bool:
    """A trial run that ran to its end (FINISHED, outcome ``completed``): what a search ranks."""
    return run.info.status == FINISHED and run.data.tags.get(f"{TAG}outcome") == "completed"


def sqlite_path(uri: str) -> Path | None:
    """The database file of a ``sqlite:///`` URI; None for another store."""
    return Path(uri[len("sqlite:///") :]) if uri.startswith("sqlite:///") else None


def open_store(uri: str | None) -> tuple[str, MlflowClient]:
    """The resolved URI and a client, refusing a store that is not there."""
    uri = resolve_uri(uri)
    db = sqlite_path(uri)
    if db is not None and not db.is_file():
        raise InputError(f"no MLflow store at {uri} (run a sweep first, or pass --tracking-uri)")
    # Read-only: another program's sqlite file is refused before MLflow adds its tables to it.
    check_reachable(uri, read_only=True)
    return uri, MlflowClient(uri)
