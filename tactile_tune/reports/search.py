"""The report's search sections: every suggested trial, Optuna's history and importance
plots, and the best configuration's confirmation repeats beside the paper's optimum.

The plots come from an in-memory Optuna study rebuilt from the MLflow record
(the searched values and their distributions), so they need nothing but the store.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from tactile_tune.reports import paper  # noqa: E402
from tactile_tune.reports.document import Section, Table  # noqa: E402
from tactile_tune.reports.record import SweepRecord  # noqa: E402
from tactile_tune.reports.stats import fmt_cell, fmt_pct, summarize  # noqa: E402
from tactile_tune.search_spaces.search import Dist, dists_from_json  # noqa: E402
from tactile_tune.tracking.store import TAG, completed  # noqa: E402
from tactile_tune.trials import short_value  # noqa: E402


def sections(rec: SweepRecord, images: Path) -> list[Section]:
    """The glove search: every suggestion, then the best configuration's repeats."""
    out = trials_section(
        rec, images, (("val_top1", "val top-1"), ("test_top1", "test top-1")), "Each trial ran once with its own seed."
    )
    if out is None:
        return []
    best = [r for r in rec.finished if r.data.tags.get(f"{TAG}study") == "best"]
    return [out, _best(best)] if best else [out]


def trials_section(rec: SweepRecord, images: Path, columns: tuple[tuple[str, str], ...], note: str) -> Section | None:
    """Every suggested trial of a search (None for a grid sweep), with Optuna's plots.

    ``columns`` are (metric, header) pairs; the first is the search's objective.
    """
    text = rec.parent.data.tags.get(f"{TAG}search")
    if not text:
        return None
    spec = json.loads(text)
    dists = dists_from_json(text)
    metric = spec.get("metric", "val_top1")
    runs = sorted(
        (r for r in rec.runs if r.data.tags.get(f"{TAG}study") == rec.tag("study")), key=lambda r: r.info.start_time
    )
    rows = []
    for i, r in enumerate(runs):
        m, cfg = r.data.metrics, json.loads(r.data.tags.get(f"{TAG}config", "{}"))
        rows.append(
            [
                str(i),
                *(short_value(cfg.get(k)) for k in dists),
                *(fmt_pct(m.get(c)) for c, _ in columns),
                r.data.tags.get(f"{TAG}outcome", r.info.status.lower()),
            ]
        )
    text = [
        f"Optuna {spec['sampler']} sampler, scheduler {spec['scheduler']}, {spec['trials']} trials over "
        + ", ".join(f"{k} {d.describe()}" for k, d in dists.items())
        + f", maximising {metric}. "
        + note
        + (
            " 'stopped' trials were ended early by ASHA and are left out of the means."
            if spec["scheduler"] == "asha"
            else ""
        )
    ]
    images_out = []
    study = _optuna_study(runs, dists, metric)
    label = dict(columns)[metric]
    for name, what, fn in (
        ("optuna_history.png", f"optimisation history ({label})", "plot_optimization_history"),
        ("optuna_importance.png", "parameter importances (fANOVA)", "plot_param_importances"),
    ):
        if _plot(study, fn, images / name):
            images_out.append((name, what))
        else:
            text.append(f"No {what} plot: too few completed trials.")
    return Section(
        "Search: every suggested configuration",
        text,
        [Table("search_trials", ["#", *dists, *(h for _, h in columns), "outcome"], rows)],
        images_out,
    )


def _best(runs) -> Section:
    cols = ("test_top1", "test_cluster_top1", "test_top3", "test_cluster_top3")
    cfg = json.loads(runs[0].data.tags[f"{TAG}config"])
    stats = {m: summarize([r.data.metrics.get(m) for r in runs]) for m in cols}
    ref = paper.GLOVE_TABLE_1["after"]
    return Section(
        "Search: the best configuration, repeated",
        [
            f"The best trial by final validation top-1 among those that ran every epoch "
            f"({cfg['value']}), trained again {len(runs)} time(s) with fresh seeds, so a lucky "
            f"seed does not make the number. The paper's optimised configuration (its data) is beside it."
        ],
        [
            Table(
                "search_best",
                ["configuration", "n", *(c.replace("_", " ") for c in cols)],
                [
                    [cfg["value"], str(len(runs)), *(fmt_cell(stats[m]) for m in cols)],
                    ["paper: optimised (Table 1)", "—", *(f"{p:.1f}" for p in ref)],
                ],
                data=[
                    {
                        "configuration": cfg["value"],
                        **{f"{m}_{k}": stats[m][k] for m in cols for k in ("n", "mean", "std", "ci95")},
                    }
                ],
            )
        ],
    )


def _optuna_study(runs, dists: dict[str, Dist], metric: str):
    import optuna
    from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution
    from optuna.trial import TrialState, create_trial

    def to_optuna(d: Dist):
        if d.kind == "choice":
            return CategoricalDistribution(list(d.args))
        if d.kind == "randint":
            return IntDistribution(int(d.args[0]), int(d.args[1]))
        return FloatDistribution(float(d.args[0]), float(d.args[1]), log=d.kind == "loguniform")

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="maximize")
    for r in runs:
        cfg = json.loads(r.data.tags.get(f"{TAG}config", "{}"))
        if any(k not in cfg for k in dists):
            continue
        complete = completed(r) and metric in r.data.metrics
        study.add_trial(
            create_trial(
                params={k: cfg[k] for k in dists},
                distributions={k: to_optuna(d) for k, d in dists.items()},
                value=r.data.metrics[metric] if complete else None,
                state=TrialState.COMPLETE if complete else TrialState.PRUNED,
            )
        )
    return study


def _plot(study, fn: str, path: Path) -> bool:
    from optuna.visualization import matplotlib as ovm

    if sum(t.value is not None for t in study.trials) < 2:
        return False
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            ax = getattr(ovm, fn)(study)
        except (ValueError, RuntimeError, ZeroDivisionError):
            return False
    fig = ax.figure
    fig.set_size_inches(7, 4)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True
