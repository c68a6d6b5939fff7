"""The material paper's tables and figures, from an nshot sweep's MLflow record:
Tables I and II, the sample-efficiency curve, the regularisation-strength plot
(Fig. 5) and the t-SNE (Fig. 6), all from the per-split artifacts."""

from __future__ import annotations

import csv
import json
import math
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tactile_tune.reports import paper  # noqa: E402
from tactile_tune.reports.document import Report, Section, Table, banner  # noqa: E402
from tactile_tune.reports.record import SweepRecord  # noqa: E402
from tactile_tune.reports.stats import fmt_cell, fmt_pct  # noqa: E402
from tactile_tune.tracking.store import TAG  # noqa: E402


def protocol_runs(rec: SweepRecord) -> list:
    """The finished per-split trials: all of a grid sweep's, a search's confirmation trials."""
    if not rec.parent.data.tags.get(f"{TAG}search"):
        return rec.finished
    return [r for r in rec.finished if r.data.tags.get(f"{TAG}study") == "best"]


def load_rows(rec: SweepRecord) -> dict[int, tuple[str, list[tuple]]]:
    """split index -> (run id, rows of (kind, method, shots, run, s_factor, accuracy))."""
    out = {}
    for run in protocol_runs(rec):
        with rec.artifact(run, "accuracies.csv").open() as f:
            rows = [
                (r["kind"], r["method"], int(r["shots"]), int(r["run"]), float(r["s_factor"]), float(r["accuracy"]))
                for r in csv.DictReader(f)
            ]
        out[int(run.data.params["split"])] = (run.info.run_id, rows)
    return out


def table_one(splits: dict) -> list[dict]:
    """Mean over every split and run; CI = 1.96 std / sqrt(tasks) (the few-shot convention)."""
    per = defaultdict(list)
    sig = defaultdict(list)
    for _, rows in splits.values():
        by_split = defaultdict(list)
        for kind, m, n, _, _, a in rows:
            if kind == "method":
                per[(m, n)].append(a)
                by_split[(m, n)].append(a)
        for key, accs in by_split.items():
            sig[key].append(float(np.std(accs, ddof=1)) if len(accs) > 1 else math.nan)
    out = []
    for (m, n), accs in per.items():
        a = np.asarray(accs)
        out.append(
            {
                "method": m,
                "shots": n,
                "tasks": len(a),
                "mean": float(a.mean()),
                "std": float(a.std(ddof=1)) if len(a) > 1 else math.nan,
                "ci95": 1.96 * float(a.std(ddof=1)) / math.sqrt(len(a)) if len(a) > 1 else math.nan,
                "sigmaR": float(np.nanmean(sig[(m, n)])) if sig[(m, n)] else math.nan,
            }
        )
    return out


def split_means(splits: dict, method: str, n: int) -> dict[int, tuple[float, float]]:
    out = {}
    for i, (_, rows) in splits.items():
        accs = [a for kind, m, k, _, _, a in rows if kind == "method" and m == method and k == n]
        if accs:
            out[i] = (float(np.mean(accs)), float(np.std(accs, ddof=1)) if len(accs) > 1 else math.nan)
    return out


def efficiency_factor(curve_nk: dict[int, float], target: float) -> float | None:
    """The (interpolated) n at which NK first reaches ``target``, i.e. the factor over 1 shot."""
    ns = sorted(curve_nk)
    for lo, hi in zip(ns, ns[1:]):
        if curve_nk[lo] < target <= curve_nk[hi]:
            return lo + (target - curve_nk[lo]) / (curve_nk[hi] - curve_nk[lo]) * (hi - lo)
    if ns and curve_nk[ns[0]] >= target:
        return float(ns[0])
    return None


def build(rec: SweepRecord, out: Path) -> tuple[Report, list[tuple]]:
    """Tables I and II, the sample-efficiency curve, Fig. 5 and Fig. 6 (images in ``out/images``)."""
    images = out / "images"
    images.mkdir(parents=True, exist_ok=True)
    report = Report(
        f"n-shot transfer: sweep {rec.name} ({rec.tag('profile')} profile)",
        banner(
            rec,
            "Each cell: mean ± std [95% CI = 1.96 std/sqrt(tasks), the few-shot convention] over every "
            "split and run, in %.",
        ),
    )
    searched = _search_sections(rec, images)
    report.sections += searched
    splits = load_rows(rec)
    if not splits:
        report.sections.append(Section("No results yet", ["No split of this sweep has finished."]))
        return report, []
    t1 = sorted(table_one(splits), key=lambda r: (r["shots"], r["method"]))
    methods = list(dict.fromkeys(r["method"] for r in t1))
    shots = sorted({r["shots"] for r in t1})
    cell = {(r["method"], r["shots"]): r for r in t1}
    ref = "OL-mean" if "OL-mean" in methods else methods[0]
    means = split_means(splits, ref, shots[0])
    hard, easy = min(means, key=lambda i: means[i][0]), max(means, key=lambda i: means[i][0])
    if searched:
        report.sections.append(_tuned(rec, cell, shots))
    report.sections += [_table_i(cell, methods, shots), _table_ii(splits, cell, ref, shots[0], hard, easy)]
    curve = _efficiency(cell, ref, shots)
    _plot_curve(cell, shots, images / "accuracy_vs_n.png")
    curve.images.append(("accuracy_vs_n.png", "accuracy against shots n, mean and 95% CI over tasks"))
    report.sections.append(curve)
    if _plot_strength(splits, images / "regularisation_strength.png"):
        report.sections.append(
            Section(
                "Regularisation strength (paper Fig. 5)",
                [
                    "OL-mean accuracy with its L2 strength scaled around the computed s = 1/(2 sigma^2); "
                    "the paper finds the computed s at the optimum."
                ],
                images=[("regularisation_strength.png", "OL-mean accuracy against the L2 strength")],
            )
        )
    _plot_tsne(rec, splits, {"hardest": hard, "easiest": easy}, images / "tsne.png")
    report.sections.append(
        Section(
            "t-SNE of the task features (paper Fig. 6)",
            [
                f"Features u of the knowledge-trained network for the task classes of the hardest (split {hard}) "
                f"and the easiest (split {easy}) split by {ref} at n={shots[0]}."
            ],
            images=[("tsne.png", "t-SNE of task-class features")],
        )
    )
    summary = [(r["method"], str(r["shots"]), fmt_pct(r["mean"]), f"±{fmt_pct(r['ci95'])}") for r in t1]
    return report, summary


def _search_sections(rec: SweepRecord, images: Path) -> list[Section]:
    from tactile_tune.reports.search import trials_section
    from tactile_tune.trials import INNER_SPLIT, INNER_VAL_CLASSES

    base = json.loads(rec.parent.data.tags.get(f"{TAG}search", "{}")).get("base", {})
    columns = (("val_acc", "val acc"), *((f"val_acc_{n}shot", f"val acc n={n}") for n in base.get("shots", [])))
    out = trials_section(
        rec,
        images,
        columns,
        f"Every trial fitted {base.get('method')} with its knobs on the same "
        f"{base.get('runs')} episodes of {INNER_VAL_CLASSES} inner-validation classes, drawn "
        f"from split {INNER_SPLIT}'s knowledge classes; val acc is the mean over the episodes "
        f"and n. No task class was used.",
    )
    return [out] if out is not None else []


def _tuned(rec: SweepRecord, cell: dict, shots: list[int]) -> Section:
    """The best knobs beside the defaults, on the held-out task classes of the splits."""
    from tactile_tune.search_spaces.nshot_search import TUNED
    from tactile_tune.trials import INNER_SPLIT, short_value

    runs = protocol_runs(rec)
    cfg = json.loads(runs[0].data.tags[f"{TAG}config"])
    method = cfg["methods"][0]
    knobs = cfg["tuned"][method]
    rows, data = [], []
    for label, what in (
        (method, "default"),
        (method + TUNED, ", ".join(f"{k}={short_value(v)}" for k, v in knobs.items())),
    ):
        rows.append([label, what, *(_cell(cell[(label, n)]) if (label, n) in cell else "—" for n in shots)])
        data += [{"method": label, "knobs": what, **cell[(label, n)]} for n in shots if (label, n) in cell]
    return Section(
        f"Search: {method}'s best knobs against its defaults",
        [
            f"The best trial's knobs (by val acc) and the method's defaults, each on the held-out task "
            f"classes of {len(runs)} class split(s) x {cfg['runs']} runs (the protocol). Only split "
            f"{INNER_SPLIT}'s task classes are strictly unseen by the search: the other splits' task "
            f"classes are among split {INNER_SPLIT}'s knowledge classes, which the search used."
        ],
        [Table("search_tuned", ["method", "knobs", *(f"n={n}" for n in shots)], rows, data=data)],
    )


def _cell(r: dict) -> str:
    """A ``table_one`` row as a cell: its tasks are the summary's n."""
    return fmt_cell({**r, "n": r["tasks"]})


def _table_i(cell: dict, methods: list[str], shots: list[int]) -> Section:
    rows = []
    for m in methods:
        cells = [_cell(cell[(m, n)]) if (m, n) in cell else "—" for n in shots]
        ref = paper.NSHOT_TABLE_I.get(m)
        rows.append([m, *cells, "/".join(map(str, ref)) if ref else "—"])
    return Section(
        "Table I: 6-way n-shot accuracy",
        [f"Tasks per cell: {next(iter(cell.values()))['tasks']} (splits x runs)."],
        [
            Table(
                "table1",
                ["method", *(f"n={n}" for n in shots), "paper n=1/5/10"],
                rows,
                data=[{k: v for k, v in r.items()} for r in cell.values()],
            )
        ],
    )


def _table_ii(splits, cell, ref: str, n: int, hard: int, easy: int) -> Section:
    means, nk = split_means(splits, ref, n), split_means(splits, "NK", n)
    p = paper.NSHOT_TABLE_II
    rows = []
    for label, i in (("hard", hard), ("easy", easy)):
        rows.append(
            [
                f"{label} (split {i})",
                _with_sigma(*means[i]),
                _with_sigma(*nk[i]) if i in nk else "—",
                f"{p[label][0]} ({p[label][1]})",
                f"{p[label][2]}",
            ]
        )
    r_ref, r_nk = cell[(ref, n)], cell.get(("NK", n))
    rows.append(
        [
            "mean",
            _with_sigma(r_ref["mean"], r_ref["sigmaR"]),
            _with_sigma(r_nk["mean"], r_nk["sigmaR"]) if r_nk else "—",
            f"{p['mean'][0]} ({p['mean'][1]})",
            f"{p['mean'][2]} ({p['mean'][3]})",
        ]
    )
    return Section(
        f"Table II: hardest and easiest split, {ref} and NK at n={n}",
        [
            "Accuracy in %, with sigma_R (std over the runs within a split) in brackets; "
            "the mean row's sigma_R is averaged over splits."
        ],
        [Table("table2", ["split", ref, "NK", "paper OL-mean", "paper NK"], rows)],
    )


def _with_sigma(mean: float, sigma: float) -> str:
    """``56.0 (5.5)`` in %: a mean with its sigma_R in brackets, ``—`` where one run has none."""
    return f"{fmt_pct(mean)} ({'—' if math.isnan(sigma) else fmt_pct(sigma)})"


def _efficiency(cell: dict, ref: str, shots: list[int]) -> Section:
    text = []
    r_ref = cell.get((ref, shots[0]))
    if ref == "OL-mean" and shots[0] == 1 and any(m == "NK" for m, _ in cell):
        curve = {n: cell[("NK", n)]["mean"] for n in shots if ("NK", n) in cell}
        f = efficiency_factor(curve, r_ref["mean"])
        text.append(
            "Sample efficiency: NK needs "
            + (f"about {f:.1f}x the samples" if f else f"more than {max(shots)}x the samples")
            + f" to match 1-shot OL-mean ({fmt_pct(r_ref['mean'])}%); the paper reports about "
            f"{paper.NSHOT_EFFICIENCY}x."
        )
    else:
        text.append("The sample-efficiency factor needs OL-mean at n=1 and NK in the same sweep.")
    return Section("Sample efficiency", text)


def _plot_curve(cell, shots, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(6, 4))
    for m in sorted({m for m, _ in cell}):
        ns = [n for n in shots if (m, n) in cell]
        ax.errorbar(
            ns,
            [100 * cell[(m, n)]["mean"] for n in ns],
            yerr=[0 if math.isnan(cell[(m, n)]["ci95"]) else 100 * cell[(m, n)]["ci95"] for n in ns],
            marker="o",
            capsize=3,
            label=m,
            lw=2.5 if m in ("OL-mean", "NK") else 1,
        )
    ax.set_xlabel("shots n per class")
    ax.set_ylabel("6-way accuracy (%)")
    ax.set_title("accuracy against n (95% CI)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _plot_strength(splits, path: Path) -> bool:
    acc = defaultdict(list)
    for _, rows in splits.values():
        for kind, _, _, _, f, a in rows:
            if kind == "s_factor":
                acc[f].append(a)
    if not acc:
        return False
    fs = sorted(acc)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.semilogx(fs, [100 * np.mean(acc[f]) for f in fs], marker="o")
    ax.axvline(1.0, color="k", ls="--", label="computed s = 1/(2 sigma^2)")
    ax.set_xlabel("L2 strength / computed s")
    ax.set_ylabel("OL-mean accuracy (%)")
    ax.set_title("OL-mean against the regularisation strength (paper Fig. 5)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


def _plot_tsne(rec: SweepRecord, splits, which: dict[str, int], path: Path) -> None:
    from sklearn.manifold import TSNE

    fig, axes = plt.subplots(1, len(which), figsize=(10, 4.5))
    for ax, (label, i) in zip(np.atleast_1d(axes), which.items()):
        run = next(r for r in rec.finished if r.info.run_id == splits[i][0])
        with np.load(rec.artifact(run, "task_features.npz"), allow_pickle=False) as z:
            feats, labels, classes = z["features"], z["labels"], z["classes"]
        emb = TSNE(
            n_components=2, perplexity=min(30.0, (len(feats) - 1) / 3), init="pca", random_state=0
        ).fit_transform(feats)
        for c in np.unique(labels):
            ax.scatter(*emb[labels == c].T, s=8, label=str(classes[c]))
        ax.set_title(f"{label} split ({i})")
        ax.legend(fontsize=6, markerscale=2)
    fig.suptitle("t-SNE of task-class features u (paper Fig. 6)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
