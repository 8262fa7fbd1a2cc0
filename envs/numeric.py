# ruff: noqa: FURB136, PLR0124  (conditionals beat the min/max builtins on hot paths; x != x is a NaN test)
"""Scalar helpers the env code shares, with or without the fast layer (``envs/fast/``)."""

from __future__ import annotations

import numpy as np

_clip = np.clip


def clip_value(value, lower, upper):
    """The value (not necessarily the type) of ``np.clip(value, lower, upper)`` for a real scalar ``value``."""
    if lower == lower and upper == upper:
        clipped = lower if lower > value else value  # max(value, lower)
        return upper if upper < clipped else clipped  # min(clipped, upper)
    return _clip(value, lower, upper)
