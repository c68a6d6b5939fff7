"""The performance targets, checked where they are measured: in the benchmark scripts.

A script calls :func:`check` for each target it measures, then :func:`verdict`.
A missed target prints ``NOT met`` and the script exits with status 1, so a
benchmark run says plainly whether its targets hold.  No unit test times
anything: a test on a shared 2-core machine would fail by chance.

A script that measures without a target (a projection, a ratio the code decides by) calls
:func:`measure` for each number a table reports, then :func:`verdict` too.

With ``BENCH_TARGETS_JSON`` set to a path, :func:`verdict` also writes the checks and the
measurements there as JSON (``bench/run.py`` sets it for each script it runs, and keeps the
results as data).
"""

from __future__ import annotations

import json
import operator
import os
import sys

_OPS = {"<=": operator.le, ">=": operator.ge, "<": operator.lt}
_checks: list[dict] = []
_measures: list[dict] = []


def check(what: str, value: float, op: str, limit: float) -> bool:
    """Print ``target WHAT OP LIMIT: VALUE met|NOT met`` and remember the check."""
    ok = bool(_OPS[op](value, limit))
    print(f"target {what} {op} {limit:g}: {value:.3f} {'met' if ok else 'NOT met'}")
    _checks.append({"target": what, "op": op, "limit": float(limit), "value": float(value), "met": ok})
    return ok


def measure(what: str, value: float, unit: str) -> float:
    """Print ``measured WHAT: VALUE UNIT`` and remember it."""
    print(f"measured {what}: {value:.4g} {unit}")
    _measures.append({"what": what, "value": float(value), "unit": unit})
    return value


def verdict() -> None:
    """Write the checks and measurements where ``BENCH_TARGETS_JSON`` says; exit with status 1
    when a check was missed."""
    path = os.environ.get("BENCH_TARGETS_JSON")
    if path:
        with open(path, "w") as f:
            json.dump({"checks": _checks, "measures": _measures}, f, indent=1)
    missed = [c["target"] for c in _checks if not c["met"]]
    if missed:
        print(f"{len(missed)} target(s) not met: {', '.join(missed)}")
        sys.exit(1)
