"""A report as plain data (sections of text, tables and images) and its renderings.

The builders (``glove``, ``nshot``) only decide what goes in; this module
alone knows Markdown, HTML and CSV.  A written report is one file,
``report.md`` or ``report.html``, with ``images/`` beside it, or one CSV file
per table for ``--format csv``.  Every report opens with the same banner
(:func:`banner`): what data the sweep ran on and what of it is missing.
"""

from __future__ import annotations

import csv
import html
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from tactile_tune.reports.record import SweepRecord

FORMATS = ("md", "html", "csv")


@dataclass
class Table:
    name: str  # the CSV file's stem
    header: list[str]
    rows: list[list[str]]  # display cells
    caption: str = ""
    data: list[dict] | None = None  # numeric rows for the CSV; the display cells if None


@dataclass
class Section:
    title: str
    text: list[str] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)
    images: list[tuple[str, str]] = field(default_factory=list)  # (file under images/, caption)


@dataclass
class Report:
    title: str
    banner: list[str]  # data source and completeness, shown before anything else
    sections: list[Section] = field(default_factory=list)

    def tables(self) -> list[Table]:
        return [t for s in self.sections for t in s.tables]

    def write(self, out: Path, fmt: str) -> Path:
        """Write the report into ``out`` (images must be in ``out/images`` already)."""
        out.mkdir(parents=True, exist_ok=True)
        if fmt == "md":
            path = out / "report.md"
            path.write_text(to_markdown(self))
        elif fmt == "html":
            path = out / "report.html"
            path.write_text(to_html(self))
        elif fmt == "csv":
            path = out / "tables"
            path.mkdir(exist_ok=True)
            for t in self.tables():
                (path / f"{t.name}.csv").write_text(table_csv(t))
        else:
            raise ValueError(fmt)
        return path


def banner(rec: SweepRecord, cells: str) -> list[str]:
    """A report's opening lines: the data source, what is missing, how to read a cell."""
    status = status_line(rec)
    return [
        _data_line(rec),
        *([status] if status else []),
        f"{cells} Sweep {rec.name}, MLflow parent run {rec.parent.info.run_id}.",
    ]


def _data_line(rec: SweepRecord) -> str:
    if rec.synthetic:
        return (
            "Data: SYNTHETIC (tactile-tune's generated stand-in for the real set). "
            "These are not the paper's results; the paper's own numbers are shown beside ours "
            "for orientation only."
        )
    return f"Data: {rec.tag('data')} (the real data file this sweep was run on)."


def status_line(rec: SweepRecord) -> str | None:
    """None for a complete sweep; otherwise what is missing, and why."""
    c = rec.counts()
    missing = c["total"] - c["finished"]
    if missing <= 0 and rec.state == "finished":
        return None
    why = {
        "running": "is still running",
        "interrupted": "was interrupted",
        "finished": "finished with failed trials",
    }.get(rec.state, f"is {rec.state}")
    return (
        f"INCOMPLETE: sweep {rec.name} {why}; {missing} of {c['total']} trials are missing "
        f"from these tables ({c['running']} running or interrupted, {c['failed']} failed, "
        f"{c['pending']} not started)."
    )


def table_csv(t: Table) -> str:
    buf = io.StringIO()
    if t.data:
        w = csv.DictWriter(buf, list(t.data[0]), extrasaction="ignore")
        w.writeheader()
        w.writerows(t.data)
    else:
        w = csv.writer(buf)
        w.writerow(t.header)
        w.writerows(t.rows)
    return buf.getvalue()


def to_markdown(r: Report) -> str:
    out = [f"# {r.title}", ""]
    out += [f"> **{line}**" if i == 0 else f"> {line}" for i, line in enumerate(r.banner)]
    out += ["", "Contents: " + " · ".join(s.title for s in r.sections), ""]
    for s in r.sections:
        out += [f"## {s.title}", ""]
        for p in s.text:
            out += [p, ""]
        for t in s.tables:
            if t.caption:
                out += [f"*{t.caption}*", ""]
            out.append("| " + " | ".join(t.header) + " |")
            out.append("|" + "---|" * len(t.header))
            out += ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in t.rows]
            out.append("")
        for img, caption in s.images:
            out += [f"![{caption}](images/{img})", "", f"*{caption}*", ""]
    return "\n".join(out)


_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }
h1 { font-size: 1.6em; } h2 { margin-top: 2em; border-bottom: 1px solid #ddd; }
.banner { border-left: 6px solid #d9822b; background: #fff4e5; padding: .6em 1em; }
.banner p { margin: .3em 0; }
table { border-collapse: collapse; margin: .8em 0 1.5em; font-size: .9em; }
th, td { border: 1px solid #ccc; padding: .3em .6em; text-align: right; }
th { background: #f3f3f3; } td:first-child, th:first-child { text-align: left; }
caption { caption-side: top; text-align: left; font-style: italic; padding-bottom: .3em; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-style: italic; font-size: .9em; }
"""


def to_html(r: Report) -> str:
    e = html.escape
    out = [
        "<!doctype html>",
        "<html lang='en'><head><meta charset='utf-8'>",
        f"<title>{e(r.title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{e(r.title)}</h1>",
        "<div class='banner'>"
        + "".join(
            f"<p>{'<strong>' + e(line) + '</strong>' if i == 0 else e(line)}</p>" for i, line in enumerate(r.banner)
        )
        + "</div>",
        "<nav><p>Contents: "
        + " · ".join(f"<a href='#s{i}'>{e(s.title)}</a>" for i, s in enumerate(r.sections))
        + "</p></nav>",
    ]
    for i, s in enumerate(r.sections):
        out.append(f"<h2 id='s{i}'>{e(s.title)}</h2>")
        out += [f"<p>{e(p)}</p>" for p in s.text]
        for t in s.tables:
            out.append("<table>" + (f"<caption>{e(t.caption)}</caption>" if t.caption else ""))
            out.append("<tr>" + "".join(f"<th>{e(h)}</th>" for h in t.header) + "</tr>")
            out += ["<tr>" + "".join(f"<td>{e(c)}</td>" for c in row) + "</tr>" for row in t.rows]
            out.append("</table>")
        for img, caption in s.images:
            out.append(
                f"<figure><img src='images/{e(img)}' alt='{e(caption)}'><figcaption>{e(caption)}</figcaption></figure>"
            )
    out.append("</body></html>")
    return "\n".join(out)
