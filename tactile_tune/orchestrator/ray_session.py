"""Connecting to Ray: a loopback-only local instance by default, or an existing cluster."""

from __future__ import annotations

import logging
import os
import socket
import tempfile
from contextlib import contextmanager

from tactile_tune.errors import InputError
from tactile_tune.orchestrator.interrupt import retake_sigterm

AUTH_HINT = (
    "set RAY_AUTH_MODE=token and give the cluster's token in RAY_AUTH_TOKEN "
    "(or a file in RAY_AUTH_TOKEN_PATH, default ~/.ray/auth_token)"
)


def connect(address: str | None, num_cpus: int | None = None) -> str:
    """Start or join Ray; return the GCS address in use.

    Without an address, start a local instance bound to 127.0.0.1.  On Linux Ray
    otherwise binds its services to the machine's network address, even with
    ``_node_ip_address``, and accepts unauthenticated jobs from the network
    (the ShadowRay class of attack); ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``
    keeps every service on loopback; ``tactile_tune/__init__.py`` sets it before
    Ray is imported.  The address check below is only a sanity check of the GCS
    address Ray reports, not of every socket it opened.

    With an address (``auto``, ``host:port`` or a ``ray://`` client address)
    it joins that cluster and never starts one.  Ray's token authentication
    is Ray's own: ``ray.init`` reads ``RAY_AUTH_MODE`` and the token from the
    environment; an explicit address never turns it on by itself (Ray's rule,
    so a token is never sent to an address the user did not mean).
    """
    import ray

    address = address or os.environ.get("RAY_ADDRESS")
    if ray.is_initialized():
        return ray.get_runtime_context().gcs_address
    if address:
        check_address(address)
        # A Ray Client server starts a server process per client and gives up if it is not up
        # in 30 s (RAY_CLIENT_SERVER_CHECK_CHANNEL_TIMEOUT_S, on the head): on a loaded head
        # that is transient, and a second connection starts a fresh one.
        attempts = CLIENT_ATTEMPTS if is_client_address(address) else 1
        for attempt in range(1, attempts + 1):
            try:
                with _stderr_held():
                    # A ray:// client streams the output of the sweep's driver task on the head.
                    ray.init(address=address, log_to_driver=is_client_address(address), configure_logging=False)
                break
            except (ConnectionError, RuntimeError, ValueError, TimeoutError) as e:
                if attempt < attempts and _CLIENT_START_FAILED in str(e):
                    continue
                raise InputError(_connect_error(address, e)) from None
        retake_sigterm()  # ray.init installed its own, which exits at once (interrupt.py)
        return ray.get_runtime_context().gcs_address
    # Ray 2.60 turns its token authentication on for a local instance and says so in a
    # warning on every start; it is the safe default, not a problem to report.
    logging.getLogger("ray._private.authentication.authentication_token_setup").setLevel(logging.ERROR)
    ray.init(
        num_cpus=num_cpus or os.cpu_count(),
        include_dashboard=False,
        _node_ip_address="127.0.0.1",
        log_to_driver=False,
        configure_logging=False,
    )
    retake_sigterm()
    gcs = ray.get_runtime_context().gcs_address
    if not gcs.startswith("127.0.0.1:"):
        ray.shutdown()
        raise RuntimeError(f"local Ray bound to {gcs}, not loopback; refusing to run")
    return gcs


CLIENT_ATTEMPTS = 2
_CLIENT_START_FAILED = "Initialization failure from server"


def is_client_address(address: str | None) -> bool:
    """A Ray Client address: this process is not a Ray node, it only talks to one."""
    return bool(address) and address.startswith("ray://")


@contextmanager
def _stderr_held():
    """Keep Ray's C++ client quiet while it connects.

    While a GCS refuses it (a wrong or missing token), ``ray.init`` logs one
    warning a second to file descriptor 2 for 20 s before it raises; the
    command line's contract is one line, which ``_connect_error`` writes.
    """
    saved = os.dup(2)
    try:
        with tempfile.TemporaryFile() as sink:
            os.dup2(sink.fileno(), 2)
            try:
                yield
            finally:
                os.dup2(saved, 2)
    finally:
        os.close(saved)


def _connect_error(address: str, error: Exception) -> str:
    """One line; an authentication refusal says how to give the token."""
    text, cause = "", error
    while cause is not None:  # Ray puts the GCS's refusal in the text of a cause
        text += str(cause)
        cause = cause.__cause__ or cause.__context__
    if "InvalidAuthToken" in text or "AuthenticationError" in text:
        return f"Ray at {address} refused this process's authentication token: {AUTH_HINT}"
    line = f"cannot connect to Ray at {address}: {str(error).splitlines()[0]}"
    if os.environ.get("RAY_AUTH_MODE", "").lower() != "token":
        return line + f" (if the cluster uses token authentication, {AUTH_HINT})"
    if is_client_address(address):  # a Ray Client refused for its token only times out
        return line + " (is the Ray Client server running there, and RAY_AUTH_TOKEN the cluster's token?)"
    return line


def check_address(address: str, timeout: float = 3.0) -> None:
    """Fail fast: ``ray.init`` on a dead address retries for minutes before it gives up."""
    if address == "auto":
        return
    hostport = address.removeprefix("ray://").rstrip("/")
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise InputError(f"bad Ray address {address!r}: expected auto, host:port or ray://host:port")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as e:
        raise InputError(f"cannot connect to Ray at {address}: {e.strerror or e}") from None
