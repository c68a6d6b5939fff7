"""The glove paper's tables and figures, from a glove_grid sweep's MLflow record.

Every cell is mean ± std [95% CI of the mean, Student t] over the repeats of
one configuration, in %.  The paper's number sits beside ours where it has one;
a profile that shortens training says which of its epochs stands for which of
the paper's.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tactile_tune.errors import InputError  # noqa: E402
from tactile_tune.reports import paper  # noqa: E402
from tactile_tune.reports.document import Report, Section, Table, banner  # noqa: E402
from tactile_tune.reports.findings import COLUMNS as FINDING_COLUMNS  # noqa: E402
from tactile_tune.reports.findings import NOT_RUN_CELLS, glove_findings, unreached
from tactile_tune.reports.glove_tables import METRICS, collect, table_rows, value_order  # noqa: E402
from tactile_tune.reports.record import SweepRecord  # noqa: E402
from tactile_tune.reports.stats import fmt_cell, summarize  # noqa: E402
from tactile_tune.tracking.store import TAG  # noqa: E402

_KNOWN = {"lr", "epochs", "batch_size", "dropout", "nframes", "arch", "optimized", "best", "search"}
TEST4 = ("test_top1", "test_top3", "test_cluster_top1", "test_cluster_top3")
CHANCE = 100 / 27  # top-1 of a uniform guess over the 27 classes, in %
STUDY_TITLES = {
    "lr": "Base learning rate",
    "epochs": "Training length (epochs)",
    "batch_size": "Batch size",
    "dropout": "Dropout p",
    "nframes": "Frames per sample N",
}
_LABEL = {
    "test_top1": "test top-1",
    "test_top3": "test top-3",
    "test_cluster_top1": "test cluster top-1",
    "test_cluster_top3": "test cluster top-3",
    "val_top1": "val top-1",
    "val_top3": "val top-3",
}


def build(rec: SweepRecord, out: Path) -> tuple[Report, list[tuple]]:
    """The report (images written to ``out/images``) and the console's summary rows."""
    images = out / "images"
    images.mkdir(parents=True, exist_ok=True)
    groups = collect(rec.client, rec.finished)
    rows = table_rows(groups)
    report = Report(
        f"Glove grid: sweep {rec.name} ({rec.tag('profile')} profile)",
        banner(
            rec,
            f"Each cell: mean ± std [95% CI of the mean, Student t] over repeats, in %; '(n=1)' marks a "
            f"single repeat, which has no spread. Chance top-1 is {CHANCE:.1f}%.",
        ),
    )
    if not rows:
        report.sections.append(Section("No results yet", ["No trial of this sweep has finished."]))
        return report, []
    epoch_of = _epoch_map(rec.tag("profile"))
    by = {(r["study"], r["value"], r["epoch"]): r for r in rows}
    split = json.loads(rec.tag("options", "{}")).get("split", "by_recording")
    racing = racing_of(rec)
    findings = glove_findings(groups, rec.synthetic, _references(rec), racing)
    missing = unreached(findings, racing)
    s = report.sections
    if findings or missing:
        s.append(_findings(findings, split, missing))
    s += [
        _study(study, [r for r in rows if r["study"] == study], images)
        for study in STUDY_TITLES
        if any(r["study"] == study for r in rows)
    ]
    custom = [st for st in dict.fromkeys(r["study"] for r in rows) if st not in _KNOWN]
    s += [_study(st, [r for r in rows if r["study"] == st], images) for st in custom]
    from tactile_tune.reports.search import sections as search_sections

    s += search_sections(rec, images)
    s += [x for x in (_table_1(by, split), _table_2(by, split), _table_3(by, epoch_of, split)) if x is not None]
    s += [
        x for x in (_random_vs_cluster(groups, images), _curves(rec, images), _best(rec, rows, images)) if x is not None
    ]
    models = _best_models(rec)
    if models is not None:
        s.append(models)
    s.append(_inference(rec))
    s.append(_appendix(rows))
    return report, [f.row() for f in findings] + [_unreached_row(m) for m in missing]


SPLIT_NAMES = {
    "by_recording": "by recording (STAG's: test recordings are never trained on)",
    "random_712": "random 7:1:2 of frames (the paper's, which leaks near-duplicate frames)",
    "holdout_recording": "by recording, validation a held-out training recording per object",
}
VAL_NOTES = {
    "by_recording": "Validation frames are the tail of the training recordings, so a "
    "configuration chosen on validation reads optimistic on test.",
    "random_712": "Validation frames are drawn from the same recordings as training and test.",
    "holdout_recording": "Validation is one whole training recording per object, never trained "
    "on, so an object with two (STAG's file has two) trains on one.",
}


def split_note(split: str) -> str:
    """What a reader must know before putting our numbers beside the paper's."""
    return (
        f"Split: {SPLIT_NAMES.get(split, split)}. The paper's numbers come from a random 7:1:2 "
        f"split of frames, which puts near-duplicates of test frames in training. "
        f"{VAL_NOTES.get(split, VAL_NOTES['by_recording'])}"
    )


def _unreached_row(m: dict) -> tuple[str, str, str, str]:
    return (m["study"], m["comparison"], NOT_RUN_CELLS, f"not resolved; {m['stopped']}")


def _findings(findings, split: str, missing: list[dict] = ()) -> Section:
    return Section(
        "Findings: what this sweep resolves",
        [
            "Each study tests what the paper claims, as comparisons fixed before the results: more "
            "frames than one help (and N = 7 beats every other N where the sweep has it); the paper's "
            "lr (1e-3), batch size (64) and dropout (0.4) beat each other value; ResNet10-v1 beats "
            "ResNet18 and ResNet50; 'after' beats 'before'; the longest training beats each shorter; "
            "cluster frames beat random ones at each N. A study of a space file has no claimed winner: "
            "its first grid point is the reference, compared two-sided with each other point.",
            "Test top-1, a minus b, with the 95% interval of the difference. Cells that share repeats "
            "are paired by seed (every configuration of a study trains repeat r with the same seed; "
            "cluster and random frames score the same model); otherwise Welch's test. A claim is "
            "resolved when its p-value, Holm-adjusted over the study's comparisons, is at most 0.05: "
            "supported in the paper's direction, contradicted the other way. Where it is not "
            "resolved, the repeats for 80% power at the paper's own difference (Tables 1 and 2) or, "
            "where the paper gives none, at the observed one. Nothing is picked on validation.",
            split_note(split),
        ],
        [
            Table(
                "findings",
                list(FINDING_COLUMNS),
                [list(f.row()) for f in findings] + [list(_unreached_row(m)) for m in missing],
                data=_finding_data(findings) + list(missing),
            )
        ],
    )


def _finding_data(findings) -> list[dict]:
    return [f.data() for f in findings]


def racing_of(rec: SweepRecord) -> dict | None:
    """A raced sweep's ``racing.json`` (its comparisons' repeats and stops); None for a sweep of
    fixed repeats.  A raced sweep stopped before its racing wrote one is judged by the
    sequential rule all the same, its rows' stops unknown."""
    raced = rec.tag("repeats", "").split()  # "auto 3 10": the racing's n_min and n_max
    if len(raced) != 3 or raced[0] != "auto":
        return None
    try:
        return json.loads(rec.artifact(rec.parent, "racing.json").read_text())
    except (InputError, OSError, ValueError):
        return {"n_min": int(raced[1]), "n_max": int(raced[2]), "stops": []}


def _references(rec: SweepRecord) -> dict[str, str]:
    """A space file's study -> its first grid point (each axis's first value), the reference its
    verdicts compare against; empty where the record has no space file (the findings then take
    the first point in the table's order)."""
    import tomllib

    import yaml

    from tactile_tune.errors import InputError
    from tactile_tune.search_spaces.base import fmt
    from tactile_tune.search_spaces.glove_grid import parse_overrides

    try:
        text = rec.artifact(rec.parent, "space.yaml").read_text()  # the file's text, YAML or TOML
        try:
            spec = yaml.safe_load(text)
        except yaml.YAMLError:
            spec = None
        if not isinstance(spec, dict):  # TOML text reads as YAML's plain string, or not at all
            spec = tomllib.loads(text)
        grid = spec["grid"]
        point = ",".join(f"{k}={fmt(parse_overrides({k: str(v[0])})[k])}" for k, v in grid.items())
    except (InputError, OSError, yaml.YAMLError, tomllib.TOMLDecodeError, KeyError, TypeError, IndexError):
        return {}
    return {rec.tag("study"): point}


def _epoch_map(profile: str) -> dict[int, int]:
    from tactile_tune.search_spaces.glove_profiles import PROFILES

    prof = PROFILES.get(profile)
    return {e: (prof.epochs(e) if prof else e) for e in paper.GLOVE_TABLE_3}


def _numeric(r: dict, keys=("study", "value", "epoch", "n")) -> dict:
    return {k: v for k, v in r.items() if not k.startswith("_") and (k in keys or "_" in k)}


def _study(study: str, rows: list[dict], images: Path) -> Section:
    from tactile_tune.search_spaces.glove_grid import STUDIES

    metrics = [*TEST4, "val_top1"]
    vary = STUDIES[study].vary if study in STUDIES else "configuration"
    header = [vary, "epoch", "n", *(_LABEL[m] for m in metrics)]
    table = Table(
        f"study_{study}",
        header,
        [[r["value"], str(r["epoch"]), str(r["n"]), *(r[f"_{m}"] for m in metrics)] for r in rows],
        data=[_numeric(r) for r in rows],
    )
    text = []
    best = max(rows, key=lambda r: _val(r, "val_top1"))
    text.append(f"Best by validation top-1: {best['value']} at epoch {best['epoch']}, val top-1 {best['_val_top1']}.")
    if study == "dropout":
        p, v1, v3 = paper.GLOVE_DROPOUT_BEST
        text.append(f"Paper: best p = {p}, with val top-1 {v1} and val top-3 {v3} (its data).")
    png = f"study_{study}.png"
    plot_study(rows, study, images / png)
    title = STUDY_TITLES.get(study, f"Study {study}" if study != "search" else "Search: mean over each suggestion")
    return Section(title, text, [table], [(png, f"{study}: test accuracy, mean and 95% CI")])


def _val(r: dict, m: str) -> float:
    v = r.get(f"{m}_mean", math.nan)
    return -1.0 if math.isnan(v) else v


def _final(by: dict, study: str, value: str) -> dict | None:
    """The row read at the end of a configuration's runs."""
    found = [r for (s, v, _), r in by.items() if s == study and v == value]
    return max(found, key=lambda r: r["epoch"]) if found else None


def _table_1(by: dict, split: str) -> Section | None:
    text = [
        "'before' is the STAG reference code's defaults (batch 32, 30 epochs, dropout 0.2, "
        "N 5, learning-rate period 100); 'after' is the paper's optimised configuration "
        "(batch 64, dropout 0.4, N 7, 200 epochs). The profile shortens training and caps N.",
        split_note(split),
    ]
    return _beside_paper(
        by,
        "optimized",
        paper.GLOVE_TABLE_1,
        ("config", "epochs"),
        ("test_top1", "test_cluster_top1", "test_top3", "test_cluster_top3"),
        Section("Table 1: before vs after optimisation", text),
        "table1",
    )


def _beside_paper(
    by: dict,
    study: str,
    paper_rows: dict[str, tuple],
    header: tuple[str, str],
    cols: tuple[str, ...],
    section: Section,
    name: str,
) -> Section | None:
    """``section`` with a table of our final row of each of the paper's configurations of
    ``study`` beside the paper's numbers; None when the sweep ran none of them."""
    rows = []
    for value, ref in paper_rows.items():
        r = _final(by, study, value)
        if r is not None:
            rows.append([value, str(r["epoch"]), str(r["n"]), *(_vs_paper(r, m, p) for m, p in zip(cols, ref))])
    if not rows:
        return None
    if any(by_n1(by, study, row[0]) for row in rows):
        section.text.append(_N1_NOTE)
    section.tables.append(Table(name, [*header, "n", *(f"{_LABEL[m]}: ours / paper" for m in cols)], rows))
    return section


def _vs_paper(r: dict, m: str, paper_value: float) -> str:
    """``ours / paper``; a cluster cell at N = 1 says it is top-1 again, not a measurement."""
    ours = "= top-1 (N=1)" if "cluster" in m and r.get("_n1") else r[f"_{m}"]
    return f"{ours} / {paper_value:.1f}"


def by_n1(by: dict, study: str, value: str) -> bool:
    r = _final(by, study, value)
    return bool(r and r.get("_n1"))


_N1_NOTE = (
    "At N = 1 the cluster columns equal top-1 by construction (one frame: both selections "
    "are the anchor alone); they are not a second measurement."
)


def _table_2(by: dict, split: str) -> Section | None:
    text = [
        "Read at the end of each architecture's longest run (the paper: 200 epochs). ResNet18 and "
        "ResNet50 are the standard structures (7x7/2 stem); the paper's ResNet10-v1 has a 3x3/1 "
        "stem and two stages. The paper's ResNet18 number is the one it credits to Sundaram et "
        "al. (2019), whose network had the 3x3 stem, so it stands beside both readings: resnet18 "
        "(7x7/2) and resnet18_3x3.",
        split_note(split),
    ]
    return _beside_paper(
        by,
        "arch",
        {a: paper.glove_table_2(a) for a in paper.GLOVE_REPORTED_ARCHS},
        ("arch", "epoch"),
        TEST4,
        Section("Table 2: architectures on the four test metrics", text),
        "table2",
    )


def _table_3(by: dict, epoch_of: dict[int, int], split: str) -> Section | None:
    archs = [a for a in paper.GLOVE_REPORTED_ARCHS if any(k[0] == "arch" and k[1] == a for k in by)]
    if not archs:
        return None
    rows = []
    for pe, ours in epoch_of.items():
        cells = [by.get(("arch", a, ours)) for a in archs]
        if all(c is None for c in cells):
            continue
        papers = {a: paper.glove_table_3(a, pe) for a in archs}
        rows.append(
            [str(pe), str(ours)]
            + [f"{c['_test_top1']} / {papers[a]:.1f}" if c else f"— / {papers[a]:.1f}" for a, c in zip(archs, cells)]
        )
    return Section(
        "Table 3: test top-1 by epochs",
        [
            "Read off each run's learning curve; 'epoch run' is the epoch this profile reads "
            "for the paper's epoch count.",
            split_note(split),
        ],
        [Table("table3", ["paper epochs", "epoch run", *(f"{a}: ours / paper" for a in archs)], rows)],
    )


def _random_vs_cluster(groups: dict, images: Path) -> Section | None:
    keys = sorted((k for k in groups if k[0] == "nframes"), key=lambda k: (int(k[1]), k[2]))
    if not keys:
        return None
    rows, data = [], []
    for k in keys:
        g = groups[k]
        rnd, clu = summarize(g["test_top1"]), summarize(g["test_cluster_top1"])
        diff = summarize(
            [c - r for r, c in zip(g["test_top1"], g["test_cluster_top1"]) if r is not None and c is not None]
        )
        rows.append([k[1], str(k[2]), str(rnd["n"]), fmt_cell(rnd), fmt_cell(clu), fmt_cell(diff)])
        data.append(
            {
                "n_frames": int(k[1]),
                "epoch": k[2],
                "n": rnd["n"],
                **{f"random_{x}": rnd[x] for x in ("mean", "std", "ci95")},
                **{f"cluster_{x}": clu[x] for x in ("mean", "std", "ci95")},
                **{f"diff_{x}": diff[x] for x in ("mean", "std", "ci95")},
            }
        )
    png = "random_vs_cluster.png"
    _plot_random_vs_cluster(data, images / png)
    return Section(
        "Random vs K-means cluster frame selection, by N",
        [
            "Test top-1 of the same trained models, scored with randomly drawn frames and with "
            "one frame per K-means cluster. The difference is paired per repeat."
        ],
        [
            Table(
                "random_vs_cluster",
                ["N", "epoch", "n", "random top-1", "cluster top-1", "cluster − random"],
                rows,
                data=data,
            )
        ],
        [(png, "test top-1 by N, random vs cluster selection (95% CI)")],
    )


def _curves(rec: SweepRecord, images: Path) -> Section | None:
    """Validation top-1 by epoch of every configuration, and how far from flat it ends."""
    curves: dict[tuple[str, str], dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for run in rec.finished:
        p = run.data.params
        if run.data.tags.get(f"{TAG}outcome") != "completed" or "study" not in p:
            continue
        for h in rec.client.get_metric_history(run.info.run_id, "val_top1"):
            curves[(p["study"], p["value"])][h.step].append(h.value)
    curves = {k: v for k, v in curves.items() if len(v) > 1}
    if not curves:
        return None
    rows, data = [], []
    for (study, value), by_epoch in sorted(curves.items(), key=lambda kv: (kv[0][0], value_order(kv[0][1]))):
        epochs = sorted(by_epoch)
        last, before = by_epoch[epochs[-1]], by_epoch[epochs[-2]]
        gain = summarize([a - b for a, b in zip(last, before)])
        means = [100 * summarize(by_epoch[e])["mean"] for e in epochs]
        rows.append([study, value, str(len(last)), " ".join(f"{m:.0f}" for m in means), fmt_cell(gain)])
        data.append(
            {
                "study": study,
                "value": value,
                "n": len(last),
                "epochs": len(epochs),
                **{f"val_top1_epoch{e}": summarize(by_epoch[e])["mean"] for e in epochs},
                **{f"last_gain_{k}": gain[k] for k in ("mean", "std", "ci95")},
            }
        )
    png = "learning_curves.png"
    _plot_curves(curves, images / png)
    return Section(
        "Learning curves: validation top-1 by epoch",
        [
            "Mean over repeats at every epoch; the last column is the change over the final epoch "
            "(paired per repeat), which says how far from flat each curve ends. Validation is the tail "
            "of the training recordings, so these read higher than test."
        ],
        [
            Table(
                "learning_curves",
                ["study", "value", "n", "val top-1 % by epoch", "last epoch's change"],
                rows,
                data=data,
            )
        ],
        [(png, "validation top-1 by epoch, mean over repeats")],
    )


def _plot_curves(curves: dict, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for (study, value), by_epoch in sorted(curves.items()):
        epochs = sorted(by_epoch)
        ax.plot(epochs, [100 * summarize(by_epoch[e])["mean"] for e in epochs], "-o", ms=3, label=f"{study} {value}")
    _axes(ax, 100)
    ax.set_xlabel("epoch")
    ax.set_title("validation top-1 by epoch")
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _best(rec: SweepRecord, rows: list[dict], images: Path) -> Section | None:
    """Per-class accuracy and the summed test confusion of the best configuration by val top-1."""
    finals = {}
    for r in rows:
        key = (r["study"], r["value"])
        if key not in finals or r["epoch"] > finals[key]["epoch"]:
            finals[key] = r
    best = max(finals.values(), key=lambda r: _val(r, "val_top1"))
    runs = [
        r
        for r in rec.finished
        if r.data.params.get("study") == best["study"] and r.data.params.get("value") == best["value"]
    ]
    per_class, matrix, classes = defaultdict(list), None, None
    for run in runs:
        try:
            pc = json.loads(rec.artifact(run, "per_class.json").read_text())
            cm = json.loads(rec.artifact(run, "confusion_matrix.json").read_text())
        except Exception:  # a run recorded without its files: leave it out of this table
            continue
        for c, v in pc.items():
            per_class[c].append(v)
        m = np.asarray(cm["matrix"])
        matrix, classes = (m if matrix is None else matrix + m), cm["classes"]
    if matrix is None:
        return None
    stats = {c: summarize(v) for c, v in per_class.items()}
    order = sorted(stats, key=lambda c: -np.nan_to_num(stats[c]["mean"], nan=-1))
    table = Table(
        "best_per_class",
        ["class", "n", "test accuracy (random selection)"],
        [[c, str(stats[c]["n"]), fmt_cell(stats[c])] for c in order],
        data=[{"class": c, **stats[c]} for c in order],
    )
    png = "best_confusion.png"
    from tactile_tune.tracking.glove_artifacts import plot_confusion

    plot_confusion(matrix, classes, images / png, title=f"summed over {len(runs)} repeat(s)")
    return Section(
        f"Best configuration: {best['study']} = {best['value']}",
        [
            f"Chosen by validation top-1, {best['_val_top1']}; its test top-1 is "
            f"{best['_test_top1']}. Per-class accuracy over its {len(runs)} repeat(s), hardest last."
        ],
        [table],
        [(png, "test confusion matrix of the best configuration, row-normalised")],
    )


def _best_models(rec: SweepRecord) -> Section | None:
    """Each network's best logged model by validation top-1 (what ``--register`` registers as
    ``tactile-tune.glove_grid.<data>.<network>@best``), with its test figure beside it; None where the
    sweep has one network only, or its runs have no logged models (records from before them)."""
    from tactile_tune.tracking.registry import best_models

    try:  # the registry's own pick: completed trials whose logged model holds the network
        best = best_models(rec.client, rec.exp_id, rec.parent.info.run_id, "val_top1")
    except Exception:  # a copied store without the logged models' rows
        return None
    if len(best) < 2:
        return None
    rows, data = [], []
    for arch in sorted(best):
        run = best[arch]
        model_id = run.data.tags[f"{TAG}model_id"]
        try:
            name = rec.client.get_logged_model(model_id).name
        except Exception:  # a copied store without the logged model's row
            name = "?"
        val, test = run.data.metrics["val_top1"], run.data.metrics.get("test_top1", math.nan)
        rows.append([arch, name, f"models:/{model_id}", f"{100 * val:.1f}", f"{100 * test:.1f}"])
        data.append({"arch": arch, "model": name, "model_id": model_id, "val_top1": val, "test_top1": test})
    return Section(
        "Best logged model of each network",
        [
            "One trial's model per network, chosen by its validation top-1 (its last epoch); the test "
            "top-1 is shown, not used to choose. These are the models `--register` registers, one "
            "registered model per data set and network, whose alias `best` moves to one only when it "
            "beats the version holding it (see the MLflow UI's Models tab, and "
            "`mlflow.search_logged_models`). A single trial, not a configuration's mean over repeats."
        ],
        [Table("best_models", ["network", "logged model", "URI", "val top-1 (%)", "test top-1 (%)"], rows, data=data)],
    )


def _inference(rec: SweepRecord) -> Section:
    """The times the sweep recorded at its end (``tracking/inference.py``): read, never measured."""
    from tactile_tune.tracking.inference import INFERENCE_FILE, recorded_inference

    data = recorded_inference(rec)
    if data is None:
        return Section(
            "Inference time per sample",
            [f"Not recorded: this sweep's parent run has no {INFERENCE_FILE} (a sweep records it at its end)."],
        )
    table_rows = [
        [
            d["arch"],
            str(d["n_frames"]),
            f"{1e3 * d['s_per_sample_batch1']:.2f}",
            f"{1e3 * d['s_per_sample_batch16']:.2f}",
            f"{paper.GLOVE_T_GPU_S * 1e3:.0f}",
        ]
        for d in data
    ]
    devices = ", ".join(sorted({d["device"] for d in data}))
    return Section(
        "Inference time per sample",
        [
            f"Measured at the end of the sweep on the machine that ran it ({devices}), untrained weights "
            f"of each architecture and N of this sweep (time depends on the shapes, not the weights); "
            f"median over repeated forward passes. The paper's t_GPU is 0.058 s, for an unstated unit "
            f"of work, on its GPU."
        ],
        [
            Table(
                "inference",
                ["arch", "N", "ms/sample, batch 1", "ms/sample, batch 16", "paper t_GPU (ms)"],
                table_rows,
                data=data,
            )
        ],
    )


def _appendix(rows: list[dict]) -> Section:
    header = ["study", "value", "epoch", "n", *(_LABEL.get(m, m.replace("_", " ")) for m in METRICS)]
    return Section(
        "All configurations, every metric",
        [],
        [
            Table(
                "glove_grid",
                header,
                [[r["study"], r["value"], str(r["epoch"]), str(r["n"]), *(r[f"_{m}"] for m in METRICS)] for r in rows],
                data=[_numeric(r) for r in rows],
            )
        ],
    )


def plot_study(rows: list[dict], study: str, path: Path) -> None:
    """Test top-1 (random and cluster selection) against the study's value, or
    against epochs for the learning-curve studies, with 95% CI bars."""
    fig, ax = plt.subplots(figsize=(6, 4))
    by_epoch = len({r["epoch"] for r in rows}) > 1 and study in ("epochs", "arch")
    groups: dict[str, list[dict]] = {}
    for r in rows:
        groups.setdefault(r["value"] if by_epoch else "", []).append(r)
    top = 0.0
    for label, rs in groups.items():
        xs = [r["epoch"] for r in rs] if by_epoch else [_number(r["value"]) for r in rs]
        for metric, style in (("test_top1", "-o"), ("test_cluster_top1", "--s")):
            ys = [100 * r[f"{metric}_mean"] for r in rs]
            err = [0 if math.isnan(r[f"{metric}_ci95"]) else 100 * r[f"{metric}_ci95"] for r in rs]
            top = max([top, *(y + e for y, e in zip(ys, err) if not math.isnan(y))])
            ax.errorbar(xs, ys, yerr=err, fmt=style, capsize=3, label=f"{label} {_LABEL[metric]}".strip())
    _axes(ax, top)
    if study == "lr" and not by_epoch:
        ax.set_xscale("log")
    ax.set_xlabel("epoch" if by_epoch else study)
    ax.set_title(f"{study}: test accuracy, mean and 95% CI over repeats")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _number(value: str):
    try:
        return float(value)
    except ValueError:
        return value


def _axes(ax, top: float) -> None:
    """Accuracy from 0 with the chance level drawn, so a flat line at chance reads as one."""
    ax.axhline(CHANCE, color="grey", ls=":", lw=1, label=f"chance ({CHANCE:.1f}%)")
    ax.set_ylim(0, min(100, max(top, CHANCE) * 1.15 + 2))
    ax.set_ylabel("accuracy (%)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)


def _plot_random_vs_cluster(data: list[dict], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(6, 4))
    final = {}
    for d in data:  # the last epoch read per N
        if d["n_frames"] not in final or d["epoch"] > final[d["n_frames"]]["epoch"]:
            final[d["n_frames"]] = d
    ns = sorted(final)
    top = 0.0
    for kind, style in (("random", "-o"), ("cluster", "--s")):
        ys = [100 * final[n][f"{kind}_mean"] for n in ns]
        err = [0 if math.isnan(final[n][f"{kind}_ci95"]) else 100 * final[n][f"{kind}_ci95"] for n in ns]
        top = max([top, *(y + e for y, e in zip(ys, err) if not math.isnan(y))])
        ax.errorbar(ns, ys, yerr=err, fmt=style, capsize=3, label=f"{kind} selection")
    _axes(ax, top)
    ax.set_xlabel("frames per sample N")
    ax.set_title("test top-1: random vs K-means cluster selection")
    ax.set_xticks(ns)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
