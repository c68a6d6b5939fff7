"""The function trainable of the n-shot protocol: one class split per trial.

Per split (``docs/data_materials.md``): train the knowledge network once on the
knowledge classes (and the Siamese twin once, only if asked for), then for each
of R runs draw the support samples of every task class once, and score every
method x shot on that same draw.  The support set of n shots is the first n of
the run's permutation of each class, so the draws are nested across n and the
rest of the class is the query set (m - n samples).

Unless the config fixes ``l2``, TactNet-II's default L2 is first searched over
``l2_grid`` on the knowledge classes alone (``methods.knowledge.search_l2``); the
knowledge net trains with the chosen value, and OL, OL-FCL and NK use it.

Reports: the knowledge loss per epoch (steps 1..E), then the evaluation at step
E + 1: ``acc_<method>_<n>shot`` (mean over runs) and ``sigmaR_<method>_<n>shot``
(std over runs); every report carries ``knowledge_l2``, the L2 in use.  The
knowledge model (and the chosen L2) is checkpointed once trained, so a resumed
trial goes straight to the evaluation.
"""

from __future__ import annotations

import csv
import json
import tempfile
from pathlib import Path

import numpy as np
import ray
import torch
from ray import tune

from tactile_tune.checkpoints import (
    ACCURACIES_FILE,
    SPLIT_FILE,
    TASK_FEATURES_FILE,
    knowledge_net,
    load_knowledge,
    save_knowledge,
)
from tactile_tune.configs import NShotTrial
from tactile_tune.data.materials import MaterialDataset
from tactile_tune.methods.base import KnowledgeContext, embed_frozen, remember_features, rows_of
from tactile_tune.methods.concept_learning import ol_prior
from tactile_tune.methods.knowledge import L2_HOLDOUT, holdout_rows, search_l2, train_knowledge, train_siamese
from tactile_tune.methods.registry import create_method, method_class
from tactile_tune.runtime import ProcessUsage, device_label, resolve_precision, shared_tensor, trial_device
from tactile_tune.trials import draw_split


def class_rows(X: torch.Tensor, y: np.ndarray, classes: np.ndarray) -> tuple[torch.Tensor, np.ndarray]:
    """The samples of ``classes`` (sorted), labelled 0..len(classes)-1 by their place in it."""
    rows = np.flatnonzero(np.isin(y, classes))
    return X[torch.from_numpy(rows)], np.searchsorted(classes, y[rows])


def run_draws(y_task: np.ndarray, seed: int, split: int, runs: int) -> list[list[np.ndarray]]:
    """Per run, per task class: a permutation of that class's sample positions."""
    out = []
    for r in range(runs):
        rng = np.random.default_rng([seed, split, r])
        out.append([rng.permutation(np.flatnonzero(y_task == c)) for c in np.unique(y_task)])
    return out


def support_query(perms: list[np.ndarray], n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The first n of each class's permutation are support, the rest query."""
    s = np.concatenate([p[:n] for p in perms])
    q = np.concatenate([p[n:] for p in perms])
    sy = np.concatenate([np.full(n, c) for c, _ in enumerate(perms)])
    qy = np.concatenate([np.full(len(p) - n, c) for c, p in enumerate(perms)])
    return s, sy, q, qy


def train_nshot(config: dict, data: MaterialDataset, done: frozenset = frozenset()) -> None:
    cfg = NShotTrial.from_wire(config["trial"])
    if cfg.key in done:  # recorded as finished already: nothing to compute
        return
    device = trial_device(cfg.threads)
    usage = ProcessUsage(device)  # over the knowledge training, then over the evaluation
    task, know = draw_split(cfg.split, len(data.classes))
    X = shared_tensor(data.X)
    kx, ky = class_rows(X, data.y, know)
    ky = torch.from_numpy(ky)
    tx, ty = class_rows(X, data.y, task)
    precision = resolve_precision(cfg.precision, device)
    where = {"node": ray.get_runtime_context().get_node_id(), "device": device_label(device), "precision": precision}
    E = cfg.knowledge_epochs

    need_siamese = any(method_class(m).needs_siamese for m in cfg.methods)
    model, siamese, l2 = _restore(cfg, device, need_siamese)
    if model is None:
        l2, search = knowledge_l2(cfg, kx, ky, len(know), device, precision)
        where["knowledge_l2"] = l2
        losses: list[float] = []
        model = train_knowledge(
            kx,
            ky,
            len(know),
            E,
            cfg.knowledge_lr,
            l2,
            cfg.seed,
            device,
            feature_dim=cfg.feature_dim,
            on_epoch=lambda e, loss: losses.append(loss),
            precision=precision,
        )
        if need_siamese:
            siamese = train_siamese(
                kx,
                ky,
                cfg.siamese_epochs,
                cfg.siamese_pairs,
                cfg.margin,
                cfg.seed,
                device,
                feature_dim=cfg.feature_dim,
                precision=precision,
            )
        for e, loss in enumerate(losses[:-1]):
            tune.report({"epoch": e + 1, "train_loss": loss, **where})
        with tempfile.TemporaryDirectory() as d:
            save_knowledge(Path(d), model, siamese)
            (Path(d) / L2_FILE).write_text(json.dumps({"l2": l2}))
            tune.report(
                {"epoch": E, "train_loss": losses[-1], **where, **search, **usage.since_last()},
                checkpoint=tune.Checkpoint.from_directory(d),
            )
    where["knowledge_l2"] = l2

    knowledge = KnowledgeContext(
        model=model,
        knowledge_x=kx,
        knowledge_y=ky,
        siamese=siamese,
        device=device,
        seed=cfg.seed,
        precision=precision,
        l2_default=l2,
        epochs_finetune=cfg.finetune_steps,
        nk_epochs=cfg.nk_epochs,
        nk_steps=cfg.nk_steps,
        nk_search_episodes=cfg.nk_search_episodes,
    )
    rows, metrics = evaluate(knowledge, tx, ty, cfg)
    with tempfile.TemporaryDirectory() as d:
        # The knowledge model again: Ray keeps one checkpoint, and the tracking callback logs it from this one.
        save_knowledge(Path(d), model, siamese)
        (Path(d) / L2_FILE).write_text(json.dumps({"l2": l2}))
        _write_results(
            Path(d),
            rows,
            embed_frozen(model, tx, "u", device).cpu().numpy(),
            ty,
            [data.classes[c] for c in task],
            [data.classes[c] for c in know],
        )
        tune.report(
            {"epoch": E + 1, "knowledge_l2": l2, **metrics, **usage.since_last()},
            checkpoint=tune.Checkpoint.from_directory(d),
        )


L2_FILE = "knowledge_l2.json"  # the chosen L2, beside the knowledge model in the checkpoint


def knowledge_l2(
    cfg: NShotTrial, kx: torch.Tensor, ky: torch.Tensor, n_classes: int, device, precision: str
) -> tuple[float, dict[str, float]]:
    """The config's fixed ``l2``, or the best of ``l2_grid`` on the knowledge set (``kx, ky`` only),
    with the search's record as metrics: ``l2search_heldout`` (the held-out samples) and
    ``l2search_acc_<value>`` (each value's held-out accuracy), so a report can judge the pick."""
    grid = cfg.l2_grid
    if not grid:
        return float(cfg.l2), {}
    best, scores = search_l2(
        kx,
        ky,
        n_classes,
        grid,
        cfg.l2_epochs,
        cfg.knowledge_lr,
        cfg.seed,
        device,
        feature_dim=cfg.feature_dim,
        precision=precision,
    )
    held = holdout_rows(ky, L2_HOLDOUT, cfg.seed)[1].numel()
    return best, {"l2search_heldout": held, **{f"l2search_acc_{v:g}": a for v, a in scores.items()}}


def variants(cfg: NShotTrial) -> list[tuple[str, str, dict]]:
    """(label, method, hyperparameters) of everything a trial scores: each method with its
    defaults, and a searched method's best knobs (``cfg.tuned``) as ``<method>-tuned``."""
    return [(m, m, {}) for m in cfg.methods] + [(f"{m}-tuned", m, dict(hp)) for m, hp in cfg.tuned.items()]


def evaluate(
    knowledge: KnowledgeContext,
    tx: torch.Tensor,
    ty: np.ndarray,
    cfg: NShotTrial,
    scored: list[tuple[str, str, dict]] | None = None,
):
    """Every method x shot x run on the same draws; returns (rows, summary metrics).

    ``scored`` (default :func:`variants`) lists (label, method, hyperparameters).
    Besides ``acc_*`` and ``sigmaR_*``, every OL-FCL label gets its fits' record
    (:func:`fit_metrics`).
    """
    scored = variants(cfg) if scored is None else scored
    rows = []
    fits: dict[str, list] = {}  # label -> (steps, final loss, capped) of each OL-FCL fit
    draws = run_draws(ty, cfg.seed, cfg.split, cfg.runs)
    # Embed the task set once per frozen net; every support and query set is a subset.
    nets = {"knowledge": knowledge.model, "siamese": knowledge.siamese}
    feats = {}
    for tag, net in nets.items():
        if net is not None:
            h = embed_frozen(net, tx, "h", knowledge.device)
            with torch.no_grad():  # u = fcl(h) in eval mode: one CNN pass serves both
                feats[(tag, "h")], feats[(tag, "u")] = h, net.eval().fcl(h)
    s0 = ol_prior(knowledge.model.ol.weight)[2] if cfg.s_factors else None  # Fig. 5's computed s
    for r, perms in enumerate(draws):
        for n in cfg.shots:
            s, sy, q, qy = (torch.from_numpy(a) for a in support_query(perms, n))
            sx, qx = rows_of(tx, s), rows_of(tx, q)
            for (tag, part), f in feats.items():
                remember_features(knowledge, tag, part, sx, f[s])
                remember_features(knowledge, tag, part, qx, f[q])
            for label, name, hp in scored:
                rows.append(("method", label, n, r, 1.0, _score(name, knowledge, sx, sy, qx, qy, r, fits, label, **hp)))
            if cfg.s_factors and n == cfg.shots[0]:
                for f in cfg.s_factors:
                    acc = _score("OL-mean", knowledge, sx, sy, qx, qy, r, s=s0 * f)
                    rows.append(("s_factor", "OL-mean", n, r, f, acc))
                # Fig. 5's green cross: OL-mean at OL's default strength s = N * l2 / 2.
                s_default = len(s) * knowledge.l2_default / 2.0
                acc = _score("OL-mean", knowledge, sx, sy, qx, qy, r, s=s_default)
                rows.append(("s_default", "OL-mean", n, r, s_default / s0, acc))
    metrics = {}
    for name, _, _ in scored:
        for n in cfg.shots:
            accs = np.array([a for kind, m, k, _, _, a in rows if kind == "method" and m == name and k == n])
            metrics[f"acc_{name}_{n}shot"] = float(accs.mean())
            if len(accs) > 1:  # one run says nothing about spread
                metrics[f"sigmaR_{name}_{n}shot"] = float(accs.std(ddof=1))
    for label, records in fits.items():
        metrics.update(fit_metrics(label, records))
    return rows, metrics


def fit_metrics(label: str, records: list[tuple[int, float, bool]]) -> dict[str, float]:
    """The split's record of OL-FCL's fits under ``label``, one (steps, final loss, capped) per
    fit: whether they trained to the end.

    ``olfcl_steps_mean`` and ``olfcl_steps_max`` (Adam steps per fit), ``olfcl_loss_mean``
    (the final full-batch support objective) and ``olfcl_capped`` (how many fits the step
    cap stopped instead of the tolerance), over every run and n; ``OL-FCL-tuned`` gives
    ``olfcl_tuned_*``.
    """
    prefix = label.replace("OL-FCL", "olfcl").replace("-", "_").lower()
    steps, losses, capped = (np.array(column) for column in zip(*records))
    return {
        f"{prefix}_steps_mean": float(steps.mean()),
        f"{prefix}_steps_max": int(steps.max()),
        f"{prefix}_loss_mean": float(losses.mean()),
        f"{prefix}_capped": int(capped.sum()),
    }


def _score(name, knowledge, sx, sy, qx, qy, run: int, fits: dict | None = None, label: str = "", **hp) -> float:
    """Fit ``name`` on the support set and return its query accuracy; an OL-FCL fit is kept in
    ``fits[label]`` for :func:`fit_metrics`."""
    method = create_method(name, knowledge, seed=knowledge.seed * 1000 + run, **hp)
    method.fit(sx, sy)
    if fits is not None and name == "OL-FCL":
        fits.setdefault(label, []).append((method.steps_taken, method.final_loss, method.capped))
    with torch.no_grad():
        pred = method.predict(qx).argmax(1).cpu()
    return float((pred == qy).float().mean())


def _restore(cfg: NShotTrial, device, need_siamese: bool):
    ckpt = tune.get_checkpoint()
    if ckpt is None:
        return None, None, None
    with ckpt.as_directory() as d:
        state = load_knowledge(Path(d), device)
        chosen = Path(d) / L2_FILE
        l2 = float(json.loads(chosen.read_text())["l2"]) if chosen.is_file() else cfg.l2
    if l2 is None:  # a searched L2 whose choice was not kept: train again
        return None, None, None
    model = knowledge_net(state["model"], cfg.feature_dim).to(device)
    siamese = None
    if need_siamese:
        if state["siamese"] is None:
            return None, None, None
        siamese = knowledge_net(state["siamese"], cfg.feature_dim).to(device)
        siamese.eval()
    return model.eval(), siamese, float(l2)


def _write_results(d: Path, rows, features: np.ndarray, labels: np.ndarray, task: list[str], know: list[str]) -> None:
    """The split's results beside its knowledge model: accuracies, task features, classes."""
    _write_rows(d / ACCURACIES_FILE, rows)
    np.savez_compressed(d / TASK_FEATURES_FILE, features=features, labels=labels, classes=np.array(task))
    (d / SPLIT_FILE).write_text(json.dumps({"task_classes": task, "knowledge_classes": know}, indent=1))


def _write_rows(path: Path, rows) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["kind", "method", "shots", "run", "s_factor", "accuracy"])
        w.writerows(rows)
