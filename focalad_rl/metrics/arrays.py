"""Turning metric inputs (numpy arrays, torch tensors, lists) into numpy arrays.

Every metric function accepts torch tensors as well as numpy arrays; this is the one place that converts, so
the metric code itself stays plain numpy.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def as_float_array(value: Any) -> np.ndarray:
    """``value`` as a float64 numpy array (a torch tensor is detached and moved to the CPU first)."""
    return np.asarray(_to_numpy(value), dtype=np.float64)


def as_bool_array(value: Any) -> np.ndarray:
    """``value`` as a bool numpy array (nonzero is true)."""
    return np.asarray(_to_numpy(value)).astype(bool)


def _to_numpy(value: Any) -> Any:
    # duck-typed so that numpy-only callers never import torch
    if hasattr(value, "detach") and hasattr(value, "cpu"):
        return value.detach().cpu().numpy()
    return value
