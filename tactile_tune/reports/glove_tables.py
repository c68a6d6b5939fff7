"""The glove sweep's aggregated tables, computed from what MLflow recorded.

One row per (study, value, epoch read): mean, std and 95% CI over repeats for
each of the eight metrics.  Reading the record (not in-memory results) means a
resumed sweep's table covers every trial, whichever session ran it.
"""

from __future__ import annotations

from collections import defaultdict

from mlflow.tracking import MlflowClient

from tactile_tune.reports.record import usable
from tactile_tune.reports.stats import fmt_cell, summarize

METRICS = [f"{p}_{k}" for p in ("val", "test") for k in ("top1", "top3", "cluster_top1", "cluster_top3")]


def collect(client: MlflowClient, runs: list) -> dict[tuple[str, str, int], dict[str, list[float]]]:
    """(study, value, epoch) -> metric -> per-repeat values, from finished child runs."""
    groups: dict[tuple[str, str, int], dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for run in runs:
        # Diverged runs (a non-finite loss) have no metrics for their last epochs: they are
        # left out of the means, as are crashed and early-stopped ones.
        if not usable(run):
            continue
        p = run.data.params
        read_at = [int(e) for e in p.get("read_at", p.get("epochs", "0")).split(",")]
        if len(read_at) == 1:  # the end of the run: the latest values
            values = {m: {read_at[0]: run.data.metrics.get(m)} for m in METRICS}
        else:
            values = {m: {h.step: h.value for h in client.get_metric_history(run.info.run_id, m)} for m in METRICS}
        # A trial shared by several studies (``glove_grid._shared``) counts in each of them.
        # Its aliases are read at its last epoch only.
        members = [(p["study"], p["value"], read_at)] + [
            (*a.split(":", 1), read_at[-1:]) for a in p.get("aliases", "").split(",") if a
        ]
        for study, value, epochs in members:
            for e in epochs:
                row = groups[(study, value, e)]
                for m in METRICS:
                    row[m].append(values[m].get(e))
                row["n_frames"].append(int(p.get("n_frames", 0)))
                # Repeat r of every configuration of a study trains with one seed: the pairs.
                row["seed"].append(p.get("seed", p.get("repeat")))
    return groups


def table_rows(groups) -> list[dict]:
    rows = []
    for (study, value, epoch), metrics in sorted(
        groups.items(), key=lambda kv: (kv[0][0], value_order(kv[0][1]), kv[0][2])
    ):
        # One frame: cluster selection is the anchor alone, so its columns copy top-1.
        row = {"study": study, "value": value, "epoch": epoch, "_n1": set(metrics.get("n_frames", ())) == {1}}
        for m in METRICS:
            vals = metrics[m]
            s = summarize(vals)
            row["n"] = s["n"]
            row.update({f"{m}_mean": s["mean"], f"{m}_std": s["std"], f"{m}_ci95": s["ci95"]})
            row[f"_{m}"] = fmt_cell(s)
        rows.append(row)
    return rows


def value_order(value) -> tuple:
    """A sort key for a configuration's value: numbers in numeric order, then words."""
    try:
        return (0, float(value), "")
    except (TypeError, ValueError):
        return (1, 0.0, str(value))
