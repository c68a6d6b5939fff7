"""Sizes and episodes shared by the method tests (a plain module: test files import it, not conftest)."""

from __future__ import annotations

import contextlib

import torch
from torch import Tensor

LENGTH = 128  # TactNet-II pools globally, so short signals exercise the same code
N_KNOWLEDGE = 6
N_WAY, N_SHOT, N_QUERY = 3, 2, 3


@contextlib.contextmanager
def one_thread():
    """Tiny tensors gain nothing from intra-op threads, and on a busy machine
    OpenMP's thread hand-offs make them up to 100x slower."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def easy_episode(n_query: int = 5, seed: int = 0) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """A well-separated N_WAY-way N_SHOT-shot episode: (support_x, support_y, query_x, query_y).

    Class c presses at its own static level (1.5x the one before) with a vibration of its own
    period, plus unit noise, so both of TactNet-II's feature paths (the static map and the AC
    band energies) tell the classes apart, even through a barely trained knowledge net.  Any
    working method scores it far above chance; one that ignores its input scores chance.
    """
    gen = torch.Generator().manual_seed(seed)
    t = torch.arange(LENGTH, dtype=torch.float32)
    sx, sy, qx, qy = [], [], [], []
    for c in range(N_WAY):
        wave = torch.sin(2 * torch.pi * t / (4 + 12 * c))
        x = 100.0 * 1.5**c * (1 + 0.5 * wave)[None, :, None, None] + torch.randn(
            N_SHOT + n_query, LENGTH, 4, 4, generator=gen
        )
        sx.append(x[:N_SHOT])
        sy += [c] * N_SHOT
        qx.append(x[N_SHOT:])
        qy += [c] * n_query
    return torch.cat(sx), torch.tensor(sy), torch.cat(qx), torch.tensor(qy)
