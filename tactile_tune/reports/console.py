"""A report's console summary, as ``report`` prints it: the glove findings (each study's claims
and verdicts) or nshot's Table I means, so a reader sees the verdicts without opening the file."""

from __future__ import annotations

NSHOT_COLUMNS = ("method", "shots", "accuracy %", "±95% CI")


def columns(space: str) -> tuple[str, ...]:
    """The summary rows' headers of ``space``'s report builder (``reports/__init__.py``)."""
    if space == "nshot":
        return NSHOT_COLUMNS
    from tactile_tune.reports.findings import COLUMNS

    return COLUMNS


def print_summary(space: str, title: str, rows: list[tuple], caption: str | None = None) -> None:
    """The rows as one rich table on stdout (nothing where there are none)."""
    if not rows:
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title, caption=caption)
    for col in columns(space):
        table.add_column(col)
    for row in rows:
        table.add_row(*row)
    Console().print(table)
