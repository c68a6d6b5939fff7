"""Profiles scale the glove protocol: ``smoke`` for tests, ``quick`` (the default)
for a laptop, ``paper`` for the full protocol on a GPU or a cluster."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class GloveProfile:
    name: str
    repeats: int
    synth_size: str  # size of the synthetic data set (glove_synth.SIZES)
    samples_per_epoch: int | None  # training anchors drawn per epoch; None = all
    eval_per_class: dict[str, int | None]  # anchors per class scored in val / test
    epoch_map: dict[int, int]  # the paper's epoch counts -> this profile's
    max_frames: int  # the largest N this profile tries
    values_per_study: int | None = None  # keep only the first k values of each study
    description: str = ""
    study_fixed: dict[str, dict] = field(default_factory=dict)  # per-study fixed values of this profile
    study_values: dict[str, tuple] = field(default_factory=dict)  # per-study values, a subset of the paper's

    def epochs(self, paper_epochs: int) -> int:
        return self.epoch_map.get(paper_epochs, paper_epochs)


PROFILES = {
    p.name: p
    for p in [
        GloveProfile(
            "smoke",
            repeats=1,
            synth_size="smoke",
            samples_per_epoch=54,
            eval_per_class={"val": None, "test": None},
            epoch_map={1: 1, 30: 1, 50: 2, 100: 2, 200: 2},
            max_frames=2,
            values_per_study=2,
            description="seconds; for tests",
        ),
        # The default: every study at 3 repeats (then raced, under the CLI's default --repeats
        # auto --budget 15m), scored on the whole val and test partitions, sized so that the first
        # pass of --study all fits 15 minutes on 2 cores with bf16 units (docs/benchmarks.md).
        # Fewer values per study than the paper (its full lists are the paper profile's), each
        # chosen to test one of the paper's findings: the lr range's two ends and its usual best;
        # the batch sizes' ends and middle; dropout's 0.1 against the paper's best 0.4.  The
        # architecture study runs on one frame and without ResNet50 (at 60 samples/s on a CPU
        # core it alone would take longer than the rest of the sweep), with both readings of the
        # paper's ResNet18 (the 7x7/2 stem and the 3x3 one); the epochs study runs on
        # one frame too (at N = 3 it was a sixth of the sweep).
        GloveProfile(
            "quick",
            repeats=3,
            synth_size="quick",
            samples_per_epoch=None,
            eval_per_class={"val": None, "test": None},
            epoch_map={1: 1, 30: 3, 50: 4, 100: 5, 200: 6},
            max_frames=3,
            study_fixed={"arch": {"n_frames": 1}, "epochs": {"n_frames": 1}},
            study_values={
                "lr": (1e-1, 1e-3, 1e-6),
                "batch_size": (16, 64, 256),
                "dropout": (0.1, 0.4),
                "arch": ("resnet18", "resnet18_3x3", "resnet10_v1"),
            },
            # The budget is the run's, said on the line after this one: not named here.
            description="the default; 3 repeats per value in its first pass",
        ),
        GloveProfile(
            "paper",
            repeats=10,
            synth_size="paper",
            samples_per_epoch=None,
            eval_per_class={"val": None, "test": None},
            epoch_map={},
            max_frames=8,
            description="the full protocol: 10 repeats, up to 200 epochs; a GPU or a cluster",
        ),
    ]
}
