"""A search space, a glove network and an n-shot method that tactile-tune does not ship, for
``tests/e2e/test_extension.py`` (``docs/design.md``, "Adding a space, a network, a method").

Nothing registers on import.  The test registers into scratch copies of the registries
(:func:`register`); the trainables below reach a Ray worker pickled by value (a worker need
not be able to import ``tests``), and register the toys into the worker's registries at the
start of each trial.  A network or method added to the package itself needs neither: the
registries import the package's modules.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import torch
import torch.nn as nn
from ray import tune

from tactile_tune.errors import InputError
from tactile_tune.methods.base import FewShotMethod
from tactile_tune.methods.registry import register_method
from tactile_tune.models.registry import register_model
from tactile_tune.reports.document import Report, Section, Table
from tactile_tune.search_spaces.base import SweepPlan, TrialSpec, check_profile
from tactile_tune.search_spaces.registry import Prepared, Space


# -- a glove network: one conv layer on the stacked frames ----------------------------------
class TinyNet(nn.Module):
    def __init__(self, n_classes: int, n_frames: int, dropout: float):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(n_frames, 8, 3, padding=1), nn.BatchNorm2d(8), nn.ReLU(), nn.AdaptiveAvgPool2d(1)
        )
        self.head = nn.Sequential(nn.Flatten(), nn.Dropout(dropout), nn.Linear(8, n_classes))

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, N, 32, 32) -> (B, n_classes)
        return self.head(self.body(x))


def tiny_cnn(n_classes: int = 27, n_frames: int = 1, dropout: float = 0.4) -> nn.Module:
    return TinyNet(n_classes, n_frames, dropout)


# -- an n-shot method: the nearest class mean of the knowledge features ----------------------
class NearestMean(FewShotMethod):
    name = "NearestMean"

    def fit(self, support_x, support_y):
        n_way, _ = self._check_support(support_x, support_y)
        u = self._embed(support_x)
        self._means = torch.stack([u[support_y.to(u.device) == c].mean(0) for c in range(n_way)])

    def predict(self, query_x):
        return -torch.cdist(self._embed(query_x), self._means)


# -- a search space: a quadratic in x, one "epoch" a trial ---------------------------------
PROFILES = {"smoke": SimpleNamespace(name="smoke", description="seconds; for tests")}


def plan(study="all", profile="smoke", sets=None, threads=1, **options) -> SweepPlan:
    check_profile(profile, PROFILES)
    given = [k for k, v in options.items() if v is not None]
    if given:
        raise InputError(f"--{given[0]} does not apply to scratch")
    # The configs carry neither study nor repeat: the trial's identity is TrialSpec's.
    trials = [
        TrialSpec(f"scratch/x={x}/repeat={r}", "x", r, f"x={x} #{r}", {"x": x, "seed": r, "threads": threads})
        for x in (0.5, 1.5)
        for r in range(2)
    ]
    return SweepPlan("scratch", study, profile, trials, description="a quadratic in x, 2 values x 2 repeats")


def scratch_trial(config: dict, done: frozenset = frozenset()) -> None:
    cfg = config["trial"]
    if cfg["key"] not in done:
        tune.report({"epoch": 1, "score": -((cfg["x"] - 1.0) ** 2) + 0.01 * cfg["seed"]})


def prepare(plan: SweepPlan, data: Path | None, cache: Path) -> Prepared:
    return Prepared(trainable=scratch_trial, params={}, data_tag="synthetic", artifact_hook=None, metric="score")


def report(rec, out: Path):
    by_x: dict[str, list[float]] = {}
    for run in rec.runs:
        score = run.data.metrics.get("score")
        if score is not None:
            by_x.setdefault(run.data.params["x"], []).append(score)
    rows = [[x, f"{sum(v) / len(v):.3f}", str(len(v))] for x, v in sorted(by_x.items())]
    table = Table("scores", ["x", "mean score", "trials"], rows)
    return Report("scratch", ["data: synthetic"], [Section("Scores", tables=[table])]), []


SPACE = Space(
    name="scratch",
    summary="a toy space of the extension test",
    plan=plan,
    studies=lambda: ["x"],
    profiles=lambda: PROFILES,
    prepare=prepare,
    report=report,
    compare_cells=lambda rec: (("x",), {}),
    trainable="scratch",
    space_file=lambda spec, path, threads, sets: plan(threads=threads),
    precisions=("auto", "fp32"),
    required=("x",),
    settable={},
    check_settings=lambda sets: None,
)


def register() -> None:
    """The network and the method, into whichever registries are current, once: a copy
    unpickled again in the same worker is not registered a second time."""
    from tactile_tune.methods.registry import method_names
    from tactile_tune.models.registry import model_names

    if "tiny_cnn" not in model_names("glove"):
        register_model("glove", cost=0.5)(tiny_cnn)
    if NearestMean.name not in method_names():
        register_method(NearestMean)


# -- the package's trainables, in a worker that has registered the network and the method ---
def glove_trial(config: dict, done: frozenset = frozenset(), **params) -> None:
    from tactile_tune.trainables.glove import train_glove

    register()
    train_glove(config, done=done, **params)


def nshot_trial(config: dict, done: frozenset = frozenset(), **params) -> None:
    from tactile_tune.trainables.nshot import train_nshot

    register()
    train_nshot(config, done=done, **params)
