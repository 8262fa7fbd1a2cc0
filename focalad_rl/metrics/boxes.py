"""Rotated boxes in the plane: corners and an exact intersection test (separating axis theorem).

A box is ``[..., 5]`` = x, y, heading, length, width: centre in metres, heading in radians counter-clockwise
from +x, length along the heading and width across it, in metres. All functions broadcast over leading dims.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from focalad_rl.metrics.arrays import as_float_array

#: Boxes whose gap is at most this many metres count as touching, hence intersecting (float round-off).
TOUCH_TOLERANCE_M = 1e-9


def box_corners(boxes: Any) -> np.ndarray:
    """Corners of rotated boxes.

    Args:
        boxes: [..., 5] x, y, heading, length, width (m, rad).

    Returns:
        [..., 4, 2] corners in metres, counter-clockwise starting at front-left:
        front-left, rear-left, rear-right, front-right.
    """
    b = as_float_array(boxes)
    centre, heading, half_length, half_width = b[..., :2], b[..., 2], b[..., 3] / 2, b[..., 4] / 2
    forward = np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    left = np.stack([-np.sin(heading), np.cos(heading)], axis=-1)
    signs = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])  # (forward, left) per corner
    along = (signs[:, 0] * half_length[..., None])[..., None] * forward[..., None, :]
    across = (signs[:, 1] * half_width[..., None])[..., None] * left[..., None, :]
    return centre[..., None, :] + along + across


def boxes_intersect(boxes_a: Any, boxes_b: Any, tolerance: float = TOUCH_TOLERANCE_M) -> np.ndarray:
    """Whether rotated boxes overlap, exactly, by the separating axis theorem.

    Two convex polygons are disjoint iff some edge normal separates their projections; a rectangle has two
    distinct edge normals, so four axes decide it. Touching boxes (gap <= ``tolerance``) count as intersecting,
    as in shapely's ``intersects``. A box with a NaN or infinite value intersects everything: a broken
    prediction must never pass as collision-free.

    Args:
        boxes_a: [..., 5] x, y, heading, length, width (m, rad).
        boxes_b: [..., 5], broadcastable against ``boxes_a``.
        tolerance: gap in metres still counted as contact.

    Returns:
        [...] bool, the broadcast of the two leading shapes.
    """
    a, b = as_float_array(boxes_a), as_float_array(boxes_b)
    with np.errstate(invalid="ignore"):  # inf * 0 in a broken box gives NaN; `broken` below decides those
        a_axes, b_axes = _unit_axes(a[..., 2]), _unit_axes(b[..., 2])  # [..., 2 axes, 2]
        axes = np.concatenate(np.broadcast_arrays(a_axes, b_axes), axis=-2)  # [..., 4, 2]
        offset = (b[..., :2] - a[..., :2])[..., None, :]
        distance = np.abs(np.sum(offset * axes, axis=-1))  # centre gap projected on each axis
        reach = _projected_half_extent(a, axes) + _projected_half_extent(b, axes)
    separated = np.any(distance > reach + tolerance, axis=-1)
    broken = ~np.isfinite(a).all(axis=-1) | ~np.isfinite(b).all(axis=-1)  # NaN/inf: no gap can be trusted
    return ~separated | broken


def _unit_axes(heading: np.ndarray) -> np.ndarray:
    """[...] heading → [..., 2, 2] the box's forward and left unit vectors."""
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([np.stack([c, s], axis=-1), np.stack([-s, c], axis=-1)], axis=-2)


def _projected_half_extent(box: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Half the length of ``box`` [..., 5] projected on each unit axis [..., K, 2] → [..., K]."""
    own = _unit_axes(box[..., 2])  # [..., 2, 2]
    half_length, half_width = box[..., 3, None] / 2, box[..., 4, None] / 2
    along = np.abs(np.sum(axes * own[..., None, 0, :], axis=-1))
    across = np.abs(np.sum(axes * own[..., None, 1, :], axis=-1))
    return half_length * along + half_width * across
