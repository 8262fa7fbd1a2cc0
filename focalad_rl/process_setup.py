"""Process-wide run settings: seeds, CPU threads, the ``--device auto|cpu|cuda`` choice, a quiet headless
display for rendering."""

from __future__ import annotations

import os
import random
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager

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


@contextmanager
def headless_display() -> Iterator[None]:
    """Around code that renders with pygame/SDL (highway-env's viewer): when ``XDG_RUNTIME_DIR`` is unset or not
    a directory, point it at a private temporary one (0700) for the duration, so SDL's display init does not
    print "error: XDG_RUNTIME_DIR is invalid or not set in the environment" on a headless machine. The frames
    are unchanged; a valid ``XDG_RUNTIME_DIR`` is left alone."""
    current = os.environ.get("XDG_RUNTIME_DIR")
    if current and os.path.isdir(current):
        yield
        return
    private = tempfile.mkdtemp(prefix="focalad-xdg-")  # mkdtemp makes it 0700, as the XDG spec asks
    os.environ["XDG_RUNTIME_DIR"] = private
    try:
        yield
    finally:
        if current is None:
            os.environ.pop("XDG_RUNTIME_DIR", None)
        else:
            os.environ["XDG_RUNTIME_DIR"] = current
        shutil.rmtree(private, ignore_errors=True)
