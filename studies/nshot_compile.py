"""torch.compile in the nshot trainings' own loops: what it costs and what it saves.

Question: does compiling TactNet-II's ``forward`` and ``embed`` pay in the nshot trainings' loops?

Answer (2026-12-15, one thread, quick split 0): not on a fresh machine.  The quick knowledge
training takes 34.2 s eager, 59.1 s compiled with an empty Inductor cache (0.58x) and 27.3 s with
the cache that run left (1.25x); one paper Siamese epoch 56.2, 76.4 (0.73x) and 49.0 s (1.15x).
The library stays eager, with no compile switch (docs/benchmarks.md).

``bench/step_flops.py`` found TactNet-II's bare training step 1.31x faster
compiled, at one fixed batch shape.  This runs the real ``train_knowledge``
and ``train_siamese`` loops with the net's ``forward`` and ``embed`` compiled
(the model factory is wrapped here; the library has no compile switch),
each in a fresh process on one thread (a trial's setting), on split 0 of the
quick profile's synthetic material set:

1. the knowledge training of the quick profile (10 epochs), eager and compiled.
   Compiled runs once with an empty Inductor cache (a fresh machine) and once
   with the cache the first run left (a later process on the same machine);
2. the same for the Siamese training at the paper's size for one epoch
   (27,000 pairs): a long training, where a one-off compile should pay if
   anything does.

    python studies/nshot_compile.py [--siamese-pairs 27000]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CACHE = ".tactile_tune"


def _split():
    import torch

    from tactile_tune.data.materials_synth import synthetic_materials
    from tactile_tune.search_spaces.nshot import PROFILES
    from tactile_tune.trainables.nshot import class_rows
    from tactile_tune.trials import draw_split

    ds = synthetic_materials(Path(CACHE) / "data", samples_per_class=PROFILES["quick"].samples_per_class)
    _, know = draw_split(0, len(ds.classes))
    kx, ky = class_rows(torch.from_numpy(ds.X), ds.y, know)
    return kx, torch.from_numpy(ky), len(know)


def one(job: str, compile_: bool, seed: int, pairs: int) -> dict:
    """One measurement in this process."""
    import torch

    from tactile_tune.methods import knowledge
    from tactile_tune.search_spaces.nshot import plan

    torch.set_num_threads(1)
    if compile_:
        factory = knowledge.tactnet2

        def compiled_tactnet2(*args, **kw):
            net = factory(*args, **kw)
            # One static graph per batch shape: a dynamic-shape graph ran slower in a bare step.
            net.forward = torch.compile(net.forward, dynamic=False)
            net.embed = torch.compile(net.embed, dynamic=False)
            return net

        knowledge.tactnet2 = compiled_tactnet2
    cfg = plan("quick").trials[0].config
    kx, ky, n_know = _split()
    t = time.perf_counter()
    if job == "siamese":
        knowledge.train_siamese(kx, ky, 1, pairs, cfg["margin"], seed, feature_dim=cfg["feature_dim"])
    else:
        knowledge.train_knowledge(
            kx,
            ky,
            n_know,
            cfg["knowledge_epochs"],
            cfg["knowledge_lr"],
            cfg["l2"],
            seed,
            feature_dim=cfg["feature_dim"],
        )
    return {"seconds": time.perf_counter() - t}


def run(job: str, compile_: bool, seed: int = 0, pairs: int = 27000, cache_dir: str | None = None) -> dict:
    env = dict(os.environ)
    if cache_dir:
        env["TORCHINDUCTOR_CACHE_DIR"] = cache_dir
    cmd = [sys.executable, __file__, "--one", job, str(int(compile_)), str(seed), str(pairs)]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--siamese-pairs", type=int, default=27000)
    ap.add_argument("--one", nargs=4, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.one:
        job, c, seed, pairs = a.one
        print(json.dumps(one(job, bool(int(c)), int(seed), int(pairs))))
        return

    jobs = {
        "knowledge": "knowledge training, quick (10 epochs)",
        "siamese": f"Siamese training, 1 epoch of {a.siamese_pairs} pairs",
    }
    for job, what in jobs.items():
        with tempfile.TemporaryDirectory() as cache:
            eager = run(job, False, pairs=a.siamese_pairs)["seconds"]
            cold = run(job, True, pairs=a.siamese_pairs, cache_dir=cache)["seconds"]
            warm = run(job, True, pairs=a.siamese_pairs, cache_dir=cache)["seconds"]
        print(
            f"{what}: eager {eager:.1f}s; compiled {cold:.1f}s with an empty Inductor cache "
            f"({eager / cold:.2f}x), {warm:.1f}s with the cache that run left ({eager / warm:.2f}x)"
        )


if __name__ == "__main__":
    main()
