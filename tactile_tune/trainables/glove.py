"""The one function trainable behind every glove_grid study.

It trains one configuration (``docs/protocol_glove.md``, "Training") and reports,
once per epoch, ``train_loss`` and the eight metrics
``{val,test}_{top1,top3,cluster_top1,cluster_top3}`` as fractions in [0, 1].
Each report carries a checkpoint (model, optimiser, epoch) so an interrupted
trial resumes from its last epoch.  The last checkpoint also holds the test
confusion matrix and per-class accuracy, which the tracking callback records.

Every epoch draws from generators seeded by ``(seed, epoch)``, so a resumed run
replays exactly the epochs a straight run would have.

``precision`` (``--precision``, a recorded parameter) picks the arithmetic:
``fp32``; ``bf16``, the forward pass under ``torch.autocast`` in bfloat16 with no
loss scaling (bf16 has fp32's exponent range), on a CPU or GPU with native bf16;
``fp16``, CUDA only, with a ``GradScaler`` whose state is checkpointed with the
rest; ``auto``, bf16 where it was measured not to move results (``glove_precision``),
else fp32.  The precision a trial resolved to is tagged on its run.  Evaluation runs in the training
precision (``docs/benchmarks.md``, "Precision", measured it as faithful as fp32
scoring: the same predictions up to ties).  Trials recorded before the option
existed have no ``precision`` and ran in fp32 (or fp16 with the old ``amp``).
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import ray
import torch
import torch.nn.functional as F
from ray import tune

from tactile_tune.checkpoints import build_model, load_glove_state, save_glove_state, write_glove_final
from tactile_tune.configs import GloveTrial
from tactile_tune.frames import random_selection
from tactile_tune.glove_bundle import EVAL_PARTS, GloveBundle
from tactile_tune.models.batchnorm import recalibrate_batchnorm
from tactile_tune.runtime import ProcessUsage, autocast, device_label, resolve_precision, shared_tensor, trial_device
from tactile_tune.trials import complete_spec

AUGMENT_STD = 0.015  # the reference code's N(0, 0.015) training noise
PRECISE_BN_SAMPLES = 256
# Measured per network and precision (studies/channels_last.py, docs/benchmarks.md): on a CPU,
# channels_last pays for ResNet10-v1 in fp32 and in bf16, where oneDNN's bf16 kernels want it.
CHANNELS_LAST_ON_CPU = {"fp32": frozenset({"resnet10_v1"}), "bf16": frozenset({"resnet10_v1"})}


def lr_factor(epoch: int, period: float) -> float:
    """The paper's schedule: ``lr = base_lr * (0.1 ** (1 / p)) ** epoch`` (epoch 0-based)."""
    return (0.1 ** (1.0 / period)) ** epoch


def train_glove(config: dict, bundle: GloveBundle, done: frozenset = frozenset()) -> None:
    cfg = GloveTrial.from_wire(complete_spec(config["trial"], tune.get_context().get_trial_id()))
    if cfg.key in done:  # recorded as finished already: nothing to compute
        return
    device = trial_device(cfg.threads)
    precision = glove_precision(cfg, device)
    torch.manual_seed(cfg.seed)
    model = build_model(cfg, bundle.n_classes).to(device)
    if device.type == "cpu" and cfg.arch in CHANNELS_LAST_ON_CPU.get(precision, ()):
        model = model.to(memory_format=torch.channels_last)
    # The fused kernel: the same update, one pass over the weights (ResNet18/50 at batch 32
    # spend a quarter to a third of a CPU step in the unfused one; docs/benchmarks.md).
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, fused=True)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda e: lr_factor(e, cfg.lr_period))
    amp = precision == "fp16"
    scaler = torch.amp.GradScaler("cuda", enabled=amp)  # a pass-through when disabled
    start = _restore(model, opt, sched, scaler, device)

    # On a GPU the whole set lives there (150 MB at the paper's size): no copy per batch.
    x = shared_tensor(bundle.x).to(device)
    usage = ProcessUsage(device)
    for epoch in range(start, cfg.epochs):
        if cfg.fail_at_epoch == epoch + 1:
            raise RuntimeError(f"fault injected at epoch {epoch + 1} (--set fail_at_epoch)")
        lr = opt.param_groups[0]["lr"]  # this epoch's rate, base_lr * lr_factor(epoch)
        loss = train_epoch(model, opt, scaler, bundle, x, cfg, epoch, device, precision)
        sched.step()
        metrics = {"epoch": epoch + 1, "train_loss": loss, "lr": lr}
        if epoch == start:  # where this attempt runs: tags of the child run
            metrics["node"] = ray.get_runtime_context().get_node_id()
            metrics["device"] = device_label(device)
            metrics["precision"] = precision
        if not math.isfinite(loss):
            # A diverged run is a legitimate (bad) result, not a crash: report it and stop.
            tune.report({**metrics, "diverged": 1.0, "train_loss": float("nan")})
            return
        last = epoch + 1 == cfg.epochs
        # Every epoch scores val (random selection), the learning curve a scheduler reads; the
        # epochs a study reads (and the last) score all eight metrics on val and test.
        full = last or epoch + 1 in cfg.read_at
        with autocast(device, precision):
            precise_bn(model, bundle, x, cfg, epoch, device)
            evals = evaluate(
                model, bundle, x, cfg, device, keep_confusion=last, parts=EVAL_PARTS if full else ("val",), cluster=full
            )
        metrics.update({k: v for k, v in evals.items() if not k.startswith("_")})
        metrics.update(usage.since_last())
        with tempfile.TemporaryDirectory() as d:
            save_glove_state(Path(d), model, opt, sched, epoch + 1, scaler if amp else None)
            if last:
                write_glove_final(Path(d), evals["_confusion"], bundle.classes)
            tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(d))


# ``auto``'s bf16 paths for glove training: those where bf16 was measured, paired by seed
# against fp32, not to move test top-1 (each interval holding 0: docs/benchmarks.md, "Does bf16
# change results"): a CPU with AVX512-BF16 and no AMX tiles, at N = 1, 3 and 7.  With AMX tiles
# it moved N = 3 by -2.3 [-3.3, -1.3] points; on CUDA it was never measured.  Elsewhere ``auto``
# trains in fp32, and ``--precision bf16`` is the opt-in.
GLOVE_BF16_PATHS = ("avx512_bf16",)
# ... and only for trials of at most this many epochs, the longest measured there.  The paired
# shift grows with the length: at N = 3 it is -0.40 [-1.87, +1.07] after 3 epochs and -1.58
# [-3.50, +0.34] after 8 (cluster top-1 -2.20 [-4.32, -0.09], p_Holm 0.09 over the two), each
# of the 5 seeds lower in bf16; the paper profile's 30 to 200 epochs were never measured.
GLOVE_BF16_MAX_EPOCHS = 8


def glove_precision(cfg: GloveTrial, device: torch.device) -> str:
    """What a glove trial trains in: its precision, ``auto`` resolved on this device's bf16 path
    and for the trial's length (``GLOVE_BF16_PATHS``, ``GLOVE_BF16_MAX_EPOCHS``)."""
    requested = cfg.requested_precision()
    if requested == "auto" and cfg.epochs > GLOVE_BF16_MAX_EPOCHS:
        requested = "fp32"
    return resolve_precision(requested, device, GLOVE_BF16_PATHS)


def _restore(model, opt, sched, scaler, device) -> int:
    ckpt = tune.get_checkpoint()
    if ckpt is None:
        return 0
    with ckpt.as_directory() as d:
        state = load_glove_state(Path(d), device)
    model.load_state_dict(state["model"])
    opt.load_state_dict(state["optim"])
    sched.load_state_dict(state["sched"])
    if scaler.is_enabled() and "scaler" in state:
        scaler.load_state_dict(state["scaler"])
    return int(state["epoch"])


def train_epoch(
    model, opt, scaler, bundle: GloveBundle, x: torch.Tensor, cfg: GloveTrial, epoch: int, device, precision: str
) -> float:
    """One epoch of a trial's training, its mean loss back (public: the benchmarks time this loop)."""
    model.train()
    rng = np.random.default_rng([cfg.seed, epoch])
    torch.manual_seed(cfg.seed * 100_003 + epoch)  # dropout and noise, per epoch
    pools = bundle.pools["train"]
    order = rng.permutation(len(pools.anchors))
    if cfg.samples_per_epoch:
        order = order[: cfg.samples_per_epoch]
    idx = random_selection(pools, cfg.n_frames, rng, anchors=order)  # redrawn every epoch
    labels = torch.from_numpy(bundle.y[idx[:, 0]])
    total, seen = 0.0, 0
    for b in range(0, len(idx), cfg.batch_size):
        xb = x[torch.from_numpy(idx[b : b + cfg.batch_size])]
        xb = (xb + AUGMENT_STD * torch.randn_like(xb)).to(device)
        yb = labels[b : b + cfg.batch_size].to(device)
        with autocast(device, precision):
            loss = F.cross_entropy(model(xb).float(), yb)
        opt.zero_grad(set_to_none=True)
        scaler.scale(loss).backward()
        scaler.step(opt)
        scaler.update()
        total += loss.item() * len(yb)
        seen += len(yb)
        if not math.isfinite(total):
            return float("nan")
    return total / max(seen, 1)


@torch.no_grad()
def precise_bn(
    model, bundle: GloveBundle, x: torch.Tensor, cfg: GloveTrial, epoch: int, device, samples: int = PRECISE_BN_SAMPLES
) -> None:
    """BatchNorm statistics recomputed on ``samples`` training samples before evaluating.

    A fixed draw per (seed, epoch), with the trial's frame count and batch size
    (``models/batchnorm.py`` says why the running statistics are not enough).
    """
    pools = bundle.pools["train"]
    rng = np.random.default_rng([cfg.seed, epoch, 1])
    pos = rng.permutation(len(pools.anchors))[:samples]
    idx = random_selection(pools, cfg.n_frames, rng, anchors=pos)
    size = cfg.batch_size
    recalibrate_batchnorm(model, (x[torch.from_numpy(idx[b : b + size])].to(device) for b in range(0, len(idx), size)))


@torch.no_grad()
def predict(model, x: torch.Tensor, idx: np.ndarray, device, batch: int = 256) -> torch.Tensor:
    """Logits of shape (M, n_classes) for the (M, N) frame-index array ``idx``."""
    model.eval()
    out = [model(x[torch.from_numpy(idx[b : b + batch])].to(device)).float().cpu() for b in range(0, len(idx), batch)]
    return torch.cat(out)


def evaluate(
    model, bundle: GloveBundle, x, cfg: GloveTrial, device, keep_confusion: bool, parts=EVAL_PARTS, cluster: bool = True
) -> dict:
    """Top-1 and top-3 of every anchor of ``parts``, with random and (``cluster``) K-means frames."""
    n = cfg.n_frames
    metrics: dict = {}
    for name in parts:
        pools = bundle.pools[name]
        # Fixed draws per trial, so every epoch is scored on the same samples.
        rnd = random_selection(pools, n, np.random.default_rng([cfg.seed, 7919]))
        labels = torch.from_numpy(bundle.y[pools.anchors])
        for prefix, idx in (("", rnd), ("cluster_", bundle.clusters[(n, name)]))[: 2 if cluster else 1]:
            if prefix and n == 1:  # one frame: both selections are the anchor alone
                metrics[f"{name}_cluster_top1"] = metrics[f"{name}_top1"]
                metrics[f"{name}_cluster_top3"] = metrics[f"{name}_top3"]
                continue
            logits = predict(model, x, idx, device)
            top3 = logits.topk(min(3, logits.shape[1]), dim=1).indices
            metrics[f"{name}_{prefix}top1"] = (top3[:, 0] == labels).float().mean().item()
            metrics[f"{name}_{prefix}top3"] = (top3 == labels[:, None]).any(1).float().mean().item()
            if keep_confusion and name == "test" and not prefix:
                cm = np.zeros((bundle.n_classes,) * 2, dtype=np.int64)
                np.add.at(cm, (labels.numpy(), top3[:, 0].numpy()), 1)
                metrics["_confusion"] = cm
    return metrics


CHUNKS = 4  # parts of the epoch epoch_seconds times


def epoch_seconds(bundle: GloveBundle, config: dict | GloveTrial) -> float:
    """Wall seconds of one epoch of ``config`` in this process, as a trial runs it: training,
    precise BN and the val scoring, in the trial's precision and threads, on the CPU (no Ray,
    no checkpoint).  The budget's first measure of this machine (``orchestrator/budget.py``)."""
    import time

    cfg = GloveTrial.read(config)
    threads = torch.get_num_threads()
    torch.set_num_threads(max(1, int(cfg.threads)))
    try:
        device = torch.device("cpu")
        precision = glove_precision(cfg, device)
        torch.manual_seed(cfg.seed)
        model = build_model(cfg, bundle.n_classes).to(device)
        if cfg.arch in CHANNELS_LAST_ON_CPU.get(precision, ()):
            model = model.to(memory_format=torch.channels_last)
        opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, fused=True)
        scaler = torch.amp.GradScaler("cuda", enabled=False)
        x = shared_tensor(bundle.x)
        # Warm up first, untimed: two training batches and one scoring batch.  A trial pays
        # for its kernels' first calls once, in the unit its cost model gives its start; timed,
        # they made the rate read about twice what the trials then took (docs/benchmarks.md).
        warm = cfg.but(samples_per_epoch=2 * cfg.batch_size)
        train_epoch(model, opt, scaler, bundle, x, warm, 0, device, precision)
        with autocast(device, precision):
            pools = bundle.pools["val"]
            predict(model, x, random_selection(pools, cfg.n_frames, np.random.default_rng(0))[:256], device)
        # The epoch's training in CHUNKS parts, each timed, the fastest counted CHUNKS times: a
        # part slowed by something else starting on the machine (Ray's own processes, as the
        # sweep begins) does not count (docs/benchmarks.md, "Budgeted runs").
        samples = cfg.samples_per_epoch or len(bundle.pools["train"].anchors)
        part = cfg.but(samples_per_epoch=max(1, samples // CHUNKS))
        times = []
        for _ in range(CHUNKS):
            t0 = time.perf_counter()
            train_epoch(model, opt, scaler, bundle, x, part, 0, device, precision)
            times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        with autocast(device, precision):
            precise_bn(model, bundle, x, cfg, 0, device)
            evaluate(model, bundle, x, cfg, device, keep_confusion=False, parts=("val",), cluster=False)
        return CHUNKS * min(times) + time.perf_counter() - t0
    finally:
        torch.set_num_threads(threads)
