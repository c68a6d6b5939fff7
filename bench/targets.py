"""Issue 7's performance targets, checked where they are measured: in the benchmark scripts.

A script calls :func:`check` for each target it measures, then :func:`verdict`.
A missed target prints ``NOT met`` and the script exits with status 1, so a
benchmark run says plainly whether its targets hold.  No unit test times
anything: a test on a shared 2-core machine would fail by chance.
"""

from __future__ import annotations

import operator
import sys

_OPS = {"<=": operator.le, ">=": operator.ge, "<": operator.lt}
_missed: list[str] = []


def check(what: str, value: float, op: str, limit: float) -> bool:
    """Print ``target WHAT OP LIMIT: VALUE met|NOT met`` and remember a miss."""
    ok = _OPS[op](value, limit)
    print(f"target {what} {op} {limit:g}: {value:.3f} {'met' if ok else 'NOT met'}")
    if not ok:
        _missed.append(what)
    return ok


def verdict() -> None:
    """Exit with status 1 when any checked target was missed."""
    if _missed:
        print(f"{len(_missed)} target(s) not met: {', '.join(_missed)}")
        sys.exit(1)
