"""Sizes and helpers shared by the method tests (a plain module: test files import it, not conftest)."""

from __future__ import annotations

import contextlib

import torch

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

