"""Screenshots of a sweep's HTML report and of the MLflow UI, with headless Chromium.

    python tools/screenshots.py --sweep NAME [--space glove_grid] [--out shots/]

Run it in the folder holding ``mlflow.db`` (or pass ``--tracking-uri``).  It
renders the report with ``tactile-tune report --format html``, starts
``tactile-tune ui`` on a free loopback port, and saves one PNG of the report,
one of the experiment's run list, one of the sweep's parent run, and one of the
experiment's Models tab (the logged models, ranked by their linked metrics).  Needs
Debian's ``chromium`` package (``apt-get install chromium``).
"""

from __future__ import annotations

import argparse
import shutil
import signal
import subprocess
import sys
from pathlib import Path

from tactile_tune.reports.record import open_sweep


def shoot(url: str, png: Path, height: int = 2400, width: int = 1400) -> None:
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        sys.exit("error: chromium is not installed (apt-get install chromium)")
    subprocess.run(
        [
            chromium,
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            f"--window-size={width},{height}",
            "--virtual-time-budget=20000",
            f"--screenshot={png}",
            url,
        ],
        check=True,
        capture_output=True,
        timeout=120,
    )
    print(f"wrote {png}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sweep", required=True)
    ap.add_argument("--space", default="glove_grid")
    ap.add_argument("--tracking-uri")
    ap.add_argument("--out", type=Path, default=Path("shots"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    uri = ["--tracking-uri", args.tracking_uri] if args.tracking_uri else []
    cli = [sys.executable, "-m", "tactile_tune.cli"]
    report_dir = args.out / "report"
    subprocess.run(
        [
            *cli,
            "report",
            args.space,
            "--sweep",
            args.sweep,
            "--format",
            "html",
            "--out",
            str(report_dir),
            "--no-log",
            *uri,
        ],
        check=True,
    )
    shoot((report_dir / "report.html").resolve().as_uri(), args.out / "report.png", height=6000)

    rec = open_sweep(args.tracking_uri, args.sweep)
    ui = subprocess.Popen([*cli, "ui", "--port", "5077", *uri], stdout=subprocess.PIPE, text=True)
    try:
        url = None
        for line in ui.stdout:
            if line.strip().startswith("http://") and url is None:
                url = line.split()[0]
            if line.startswith("Ctrl-C"):
                break
        exp, parent = rec.exp_id, rec.parent.info.run_id
        shoot(f"{url}#/experiments/{exp}?workflowType=machine_learning", args.out / "ui_runs.png", height=1000)
        shoot(
            f"{url}#/experiments/{exp}/runs/{parent}?workflowType=machine_learning",
            args.out / "ui_parent.png",
            height=1400,
        )
        shoot(
            f"{url}#/experiments/{exp}/models?workflowType=machine_learning",
            args.out / "ui_models.png",
            height=700,
            width=2600,
        )
    finally:
        ui.send_signal(signal.SIGINT)
        ui.wait(timeout=30)
        rec.close()


if __name__ == "__main__":
    main()
