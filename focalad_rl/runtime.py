"""Process-wide run settings: seeds, CPU threads, and the ``--device auto|cpu|cuda`` choice."""

from __future__ import annotations

import random

import numpy as np
import torch

from focalad_rl.config import ConfigError


def seed_everything(seed: int, threads: int | None = None) -> None:
    """Seed Python, NumPy and torch; optionally fix the number of torch CPU threads."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    if threads is not None:
        torch.set_num_threads(threads)


def resolve_device(name: str) -> torch.device:
    """``auto`` → cuda when available, else cpu; ``cuda`` without a GPU is a clear error."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device 'cuda' requested but torch.cuda.is_available() is false on this machine")
    if name not in ("cpu", "cuda"):
        raise ConfigError(f"device '{name}' is not one of auto, cpu, cuda")
    return torch.device(name)
