"""The nshot trainable's draws: fixed for a seed, nested across shot counts, support never in the query."""

import numpy as np

from tactile_tune.trainables.nshot import run_draws, support_query


def test_draws_are_deterministic_and_support_never_in_query():
    y = np.repeat(np.arange(6), 100)
    d1, d2 = run_draws(y, 0, 3, 4), run_draws(y, 0, 3, 4)
    assert all(np.array_equal(a, b) for r1, r2 in zip(d1, d2) for a, b in zip(r1, r2))
    s, sy, q, qy = support_query(d1[0], 5)
    assert len(s) == 30 and len(q) == 6 * 95
    assert not set(s) & set(q)
    assert (y[s] == sy).all() and (y[q] == qy).all()
    s1 = support_query(d1[0], 1)[0]
    assert set(s1) <= set(s)  # nested across n: the same draw for every shot count


def _train_split(monkeypatch, sets=None):
    """One smoke transfer trial of split 0 on a tiny set, with Ray's reporting recorded in a list."""
    import types

    import torch

    from tactile_tune.data.materials_synth import generate_materials
    from tactile_tune.search_spaces.nshot import plan
    from tactile_tune.trainables import nshot as tr

    torch.set_num_threads(1)
    reports, searched = [], []
    monkeypatch.setattr(tr.tune, "report", lambda metrics, checkpoint=None: reports.append(metrics))
    monkeypatch.setattr(tr.tune, "get_checkpoint", lambda: None)
    node = types.SimpleNamespace(get_node_id=lambda: "node", get_assigned_resources=lambda: {"CPU": 1})
    monkeypatch.setattr(tr.ray, "get_runtime_context", lambda: node)
    real = tr.search_l2

    def spy(x, y, n_classes, grid, *a, **kw):
        searched.append((x.clone(), y.clone(), n_classes, list(grid)))
        return real(x, y, n_classes, grid, *a, **kw)

    monkeypatch.setattr(tr, "search_l2", spy)
    data = generate_materials(seed=1, samples_per_class=6, length=128)
    spec = plan("smoke", methods="OL,OL-mean", study="transfer", sets=sets, splits=1).trials[0]
    cfg = {**spec.config, "key": spec.key, "feature_dim": 8, "finetune_steps": 3}
    written = {}
    monkeypatch.setattr(tr, "_write_results", lambda d, rows, *a: written.setdefault("rows", rows))
    tr.train_nshot({"trial": cfg}, data)
    return data, cfg, reports, searched, written["rows"]


def test_the_l2_search_sees_knowledge_classes_only_and_ol_uses_its_choice(monkeypatch):
    from tactile_tune.trainables import nshot as tr
    from tactile_tune.trials import draw_split

    used, real_evaluate = [], tr.evaluate

    def evaluate(knowledge, *a, **kw):  # the L2 the methods are given: OL's s = N * l2 / 2
        used.append(knowledge.l2_default)
        return real_evaluate(knowledge, *a, **kw)

    monkeypatch.setattr(tr, "evaluate", evaluate)
    data, cfg, reports, searched, rows = _train_split(monkeypatch)
    task, know = draw_split(0, len(data.classes))
    (x, y, n_classes, grid), *more = searched
    assert not more and n_classes == len(know) == 30 and grid == [1e-4, 1e-2]
    # Every sample the search trained or scored on is a knowledge-class sample, none a task one.
    rows_know = _rows(data, know)
    assert x.shape[0] == len(rows_know) and _same(x, data.X[rows_know])
    assert set(y.tolist()) == set(range(30))
    chosen = reports[-1]["knowledge_l2"]
    assert chosen in grid and all(r["knowledge_l2"] == chosen for r in reports)
    assert used == [chosen]  # OL, OL-FCL and NK are given the searched value, not the default 1e-4
    # The search's record, for the report to judge the pick: once, with the knowledge checkpoint.
    (record,) = [r for r in reports if "l2search_heldout" in r]
    scores = {float(k[len("l2search_acc_") :]): v for k, v in record.items() if k.startswith("l2search_acc_")}
    assert sorted(scores) == grid and all(0 <= a <= 1 for a in scores.values())
    assert max(scores, key=lambda v: (scores[v], -v)) == chosen
    assert 0 < record["l2search_heldout"] < x.shape[0]
    # Fig. 5's marker: OL-mean at s = N * l2 / 2 for n = shots[0], one row a run.
    marks = [r for r in rows if r[0] == "s_default"]
    assert [(r[1], r[2], r[3]) for r in marks] == [("OL-mean", 1, 0), ("OL-mean", 1, 1)]
    assert all(r[4] > 0 and 0 <= r[5] <= 1 for r in marks)


def test_a_set_l2_is_not_searched(monkeypatch):
    _, _, reports, searched, rows = _train_split(monkeypatch, {"l2": "0.02"})
    assert searched == [] and reports[-1]["knowledge_l2"] == 0.02
    # s_default = 6 * 0.02 / 2 over the one s0 of the split: one factor for both runs.
    factors = {r[4] for r in rows if r[0] == "s_default"}
    assert len(factors) == 1 and factors.pop() > 0


def _rows(data, classes):
    return np.flatnonzero(np.isin(data.y, classes))


def _same(x, a) -> bool:
    return bool((x.numpy() == a).all())


def test_olfcl_fit_metrics_summarise_steps_loss_and_capped_fits():
    from tactile_tune.trainables.nshot import fit_metrics

    records = [(300, 0.02, False), (2000, 0.01, True), (700, 0.03, False)]
    assert fit_metrics("OL-FCL", records) == {
        "olfcl_steps_mean": 1000.0,
        "olfcl_steps_max": 2000,
        "olfcl_loss_mean": 0.02,
        "olfcl_capped": 1,
    }
    assert set(fit_metrics("OL-FCL-tuned", records[:1])) == {
        "olfcl_tuned_steps_mean",
        "olfcl_tuned_steps_max",
        "olfcl_tuned_loss_mean",
        "olfcl_tuned_capped",
    }
