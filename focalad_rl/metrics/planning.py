"""Open-loop planning metrics: L2 and collision rate at 1 s, 2 s and 3 s, following SparseDrive's protocol
except for the ego yaw of the collision boxes (see "Ego yaw" below).

Inputs are in the scene contract's ego frame (x forward, y left, metres) at 0.5 s steps, so the plan's 6 steps
cover 3 s and "at 1 s" means step index 1 (the second step).

Two conventions are in use in the literature and both are provided, labelled:

* ``"stp3"`` (ST-P3, VAD, SparseDrive, and the FocalAD paper): the value at T is the mean of the per-step values
  up to T; so ``l2_1s`` averages steps 1-2, ``l2_3s`` steps 1-6.
* ``"uniad"`` (UniAD): the value at T is the per-step value at T.

In both, ``*_avg`` is the mean of the 1 s, 2 s and 3 s values. Collision rates are **fractions** in [0, 1]; the
paper prints them as percentages (``focalad_rl.metrics.table`` multiplies by 100).

Collision, per step: the ego box (SparseDrive's 4.084 m x 1.85 m, centre 0.5 m ahead of the trajectory point
along its yaw) intersects the ground-truth box of any valid agent at that step. A plan collision counts only
where the ground-truth ego trajectory, boxed the same way, is itself free at that step (SparseDrive masks the
others out, since the GT boxes there are annotation noise). A non-finite plan point collides (never passes).

Ego yaw (where this module differs from SparseDrive's ``get_yaw`` in ``planning_eval.py``). Both take the yaw
of point t from the trajectory itself, with the ego's current position (the origin) before point 0:

* here, :func:`yaw_from_trajectory`: *backward* differences, yaw_t = atan2(p_t - p_{t-1}); a step shorter than
  :data:`MIN_STEP_FOR_YAW_M` (0.01 m) keeps the previous step's yaw, and the yaw before the first point is
  straight ahead (0);
* SparseDrive: *central* differences, yaw_t = atan2(p_{t+1} - p_{t-1}) for t < T-1, the backward difference
  for the last point; and if the first and last points are less than 0.5 m apart, every yaw is straight ahead.
  There is no per-step threshold, so a stopped tail inside a longer trajectory gets atan2(0, 0) = 0 in its
  frame, whose straight ahead is +y: the box turns sideways.

They agree exactly on straight paths at constant heading and for the last point. On a curve the backward
yaw lags the central one by about half a step: for a smooth 3.5 m lane change over 3 s the yaws differ by at
most 1.1° at 25 m/s and 2.8° at 10 m/s (points 1, 2, 4 and 5 of 6 differ; 3 and 6 agree). On stopping
plans the rules differ as described. So collision rates here are comparable with SparseDrive's in kind, not
bit for bit; L2 does not depend on the yaw at all.

Exact dataset aggregation: :func:`planning_errors` gives per-sample per-step arrays, :func:`planning_sums`
turns them into per-step sums and counts (a :class:`PlanningSums`, which adds with ``+`` across batches), and
:meth:`PlanningSums.metrics` reduces once at the end. :func:`planning_metrics` does all three for one batch.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from focalad_rl.metrics.arrays import as_bool_array, as_float_array
from focalad_rl.metrics.boxes import boxes_intersect
from focalad_rl.scene import POLICY_DT  # s between plan steps

HORIZONS_S = (1, 2, 3)
#: SparseDrive's ego box: nuScenes' Renault Zoe, metres.
EGO_LENGTH_M = 4.084
EGO_WIDTH_M = 1.85
#: The box centre sits this far ahead of the trajectory point, along the yaw (SparseDrive).
EGO_FORWARD_OFFSET_M = 0.5
#: A step shorter than this (m) gives no usable heading; the previous yaw is kept.
MIN_STEP_FOR_YAW_M = 0.01
CONVENTIONS = ("stp3", "uniad")
#: Collision denominators: "all" = every valid sample (SparseDrive), "gt_free" = only samples whose GT ego
#: trajectory is collision-free at that step.
COLLISION_DENOMINATORS = ("all", "gt_free")


def yaw_from_trajectory(xy: Any, min_step: float = MIN_STEP_FOR_YAW_M) -> np.ndarray:
    """Heading of each trajectory point from the displacement that reaches it.

    Step 0's displacement is from the origin (the ego's current position) to point 0. A displacement shorter
    than ``min_step`` keeps the previous yaw; the yaw before the first point is 0 (the ego frame's +x).

    Args:
        xy: [..., T, 2] positions in metres (ego frame, starting after the current position).
        min_step: metres.

    Returns:
        [..., T] yaw in radians, counter-clockwise from +x.
    """
    p = as_float_array(xy)[..., :2]
    previous = np.concatenate([np.zeros_like(p[..., :1, :]), p[..., :-1, :]], axis=-2)
    delta = p - previous
    raw = np.arctan2(delta[..., 1], delta[..., 0])
    moving = np.hypot(delta[..., 0], delta[..., 1]) >= min_step
    yaw = np.zeros(raw.shape)
    last = np.zeros(raw.shape[:-1])
    for t in range(raw.shape[-1]):  # T is small (6); the carry-forward is a scan
        last = np.where(moving[..., t], raw[..., t], last)
        yaw[..., t] = last
    return yaw


def ego_boxes(xy: Any, length: float = EGO_LENGTH_M, width: float = EGO_WIDTH_M,
              forward_offset: float = EGO_FORWARD_OFFSET_M) -> np.ndarray:
    """Ego boxes along a trajectory, SparseDrive-style.

    Args:
        xy: [..., T, 2] (or [..., T, 3]; heading ignored) positions in metres.
        length, width: ego box size in metres.
        forward_offset: metres the box centre is moved ahead of each point along its yaw.

    Returns:
        [..., T, 5] boxes x, y, heading, length, width.
    """
    p = as_float_array(xy)[..., :2]
    yaw = yaw_from_trajectory(p)
    centre = p + forward_offset * np.stack([np.cos(yaw), np.sin(yaw)], axis=-1)
    size = np.broadcast_to(np.array([length, width]), (*yaw.shape, 2))
    return np.concatenate([centre, yaw[..., None], size], axis=-1)


def trajectory_collisions(xy: Any, agents_future: Any, agents_future_valid: Any, **ego_box: float
                          ) -> np.ndarray:
    """Per-step collision of an ego trajectory with ground-truth agent boxes.

    Args:
        xy: [B, T, 2 or 3] ego positions (m), T <= the agents' future length.
        agents_future: [B, N, T', 5] x, y, heading, length, width per agent and step (m, rad), T' >= T.
        agents_future_valid: [B, N, T'] bool.
        **ego_box: ``length``, ``width``, ``forward_offset`` overrides for :func:`ego_boxes`.

    Returns:
        [B, T] bool: the ego box intersects at least one valid agent box at that step.
    """
    ego = ego_boxes(xy, **ego_box)  # [B, T, 5]
    steps = ego.shape[-2]
    agents = as_float_array(agents_future)[..., :steps, :5]  # [B, N, T, 5]
    valid = as_bool_array(agents_future_valid)[..., :steps]
    hit = boxes_intersect(ego[..., None, :, :], agents) & valid  # [B, N, T]
    return hit.any(axis=-2)


def planning_errors(plan: Any, ego_future: Any, ego_future_valid: Any, agents_future: Any,
                    agents_future_valid: Any, **ego_box: float) -> dict[str, np.ndarray]:
    """Per-sample per-step planning errors, for exact aggregation over a dataset.

    Args:
        plan: [B, T, 2] planned ego positions (m), T = 6 steps of 0.5 s.
        ego_future: [B, T, 2 or 3] ground-truth ego positions (heading, if present, ignored).
        ego_future_valid: [B, T] bool.
        agents_future: [B, N, T', 5] ground-truth agent boxes, T' >= T (only the first T steps are used).
        agents_future_valid: [B, N, T'] bool.
        **ego_box: ``length``, ``width``, ``forward_offset`` overrides (default: SparseDrive's box).

    Returns:
        dict of [B, T] arrays: ``l2`` (m, 0 where invalid), ``valid`` (bool), ``collision`` (bool: the plan
        collides where the GT ego does not, and the step is valid), ``gt_collision`` (bool: the GT ego
        trajectory itself collides, valid steps only).
    """
    plan_xy = as_float_array(plan)[..., :2]
    gt_xy = as_float_array(ego_future)[..., :2]
    valid = as_bool_array(ego_future_valid)
    l2 = np.where(valid, np.linalg.norm(plan_xy - gt_xy, axis=-1), 0.0)
    gt_collision = trajectory_collisions(gt_xy, agents_future, agents_future_valid, **ego_box) & valid
    plan_collision = trajectory_collisions(plan_xy, agents_future, agents_future_valid, **ego_box)
    return {"l2": l2, "valid": valid, "collision": plan_collision & valid & ~gt_collision,
            "gt_collision": gt_collision}


@dataclass(frozen=True)
class PlanningSums:
    """Per-step sums and counts over any number of samples; ``a + b`` merges two batches exactly.

    All arrays are [T] (T = 6 plan steps): ``l2_sum`` (m), ``valid_count``, ``collision_count`` (plan
    collisions where the GT ego is free), ``gt_collision_count`` (valid steps where the GT ego collides).
    """

    l2_sum: np.ndarray
    valid_count: np.ndarray
    collision_count: np.ndarray
    gt_collision_count: np.ndarray

    def __add__(self, other: PlanningSums) -> PlanningSums:
        return PlanningSums(self.l2_sum + other.l2_sum, self.valid_count + other.valid_count,
                            self.collision_count + other.collision_count,
                            self.gt_collision_count + other.gt_collision_count)

    def per_step(self, collision_denominator: str = "all") -> dict[str, np.ndarray]:
        """Per-step dataset means: ``l2`` [T] (m) and ``collision`` [T] (fraction); nan where nothing counted.

        Args:
            collision_denominator: ``"all"`` divides plan collisions by every valid sample at that step, as
                SparseDrive's code does; ``"gt_free"`` by the valid samples whose GT ego is collision-free.
        """
        return {name: value for name, (value, _) in self._per_step_counted(collision_denominator).items()}

    def _per_step_counted(self, collision_denominator: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """{name: (per-step mean [T], denominator [T])}: the denominator tells "nothing counted" (0) apart from
        a NaN mean of real samples (a broken plan), which must not be averaged away."""
        if collision_denominator not in COLLISION_DENOMINATORS:
            raise ValueError(f"collision_denominator must be one of {COLLISION_DENOMINATORS}, "
                             f"got {collision_denominator!r}")
        collision_count = self.valid_count
        if collision_denominator == "gt_free":
            collision_count = self.valid_count - self.gt_collision_count
        return {"l2": (_ratio(self.l2_sum, self.valid_count), np.asarray(self.valid_count)),
                "collision": (_ratio(self.collision_count, collision_count), np.asarray(collision_count))}

    def metrics(self, convention: str = "stp3", collision_denominator: str = "all") -> dict[str, float]:
        """The flat metric dict ``l2_1s, l2_2s, l2_3s, l2_avg, collision_1s, ..., collision_avg``.

        L2 in metres, collision as a fraction. See the module docstring for the two conventions.
        """
        if convention not in CONVENTIONS:
            raise ValueError(f"convention must be one of {CONVENTIONS}, got {convention!r}")
        out: dict[str, float] = {}
        for name, (per_step, counts) in self._per_step_counted(collision_denominator).items():
            values = [_at_horizon(per_step, counts, round(h / POLICY_DT), convention) for h in HORIZONS_S]
            for horizon, value in zip(HORIZONS_S, values):
                out[f"{name}_{horizon}s"] = value
            out[f"{name}_avg"] = float(np.mean(values))  # nan if any horizon has no sample
        return out


def planning_sums(errors: dict[str, np.ndarray]) -> PlanningSums:
    """Reduce :func:`planning_errors` output over its batch dim to a :class:`PlanningSums`."""
    valid = errors["valid"]
    return PlanningSums(l2_sum=errors["l2"].sum(axis=0), valid_count=valid.sum(axis=0),
                        collision_count=errors["collision"].sum(axis=0),
                        gt_collision_count=errors["gt_collision"].sum(axis=0))


def planning_metrics(plan: Any, ego_future: Any, ego_future_valid: Any, agents_future: Any,
                     agents_future_valid: Any, convention: str = "stp3", collision_denominator: str = "all",
                     **ego_box: float) -> dict[str, float]:
    """L2 (m) and collision rate (fraction) at 1/2/3 s and their average, for one batch.

    Args: as :func:`planning_errors`, plus ``convention`` (``"stp3"`` or ``"uniad"``) and
    ``collision_denominator`` (``"all"`` or ``"gt_free"``, see :meth:`PlanningSums.per_step`).

    Returns:
        ``{"l2_1s", "l2_2s", "l2_3s", "l2_avg", "collision_1s", "collision_2s", "collision_3s",
        "collision_avg"}``; nan where no valid step counts.
    """
    errors = planning_errors(plan, ego_future, ego_future_valid, agents_future, agents_future_valid, **ego_box)
    return planning_sums(errors).metrics(convention, collision_denominator)


def _at_horizon(per_step: np.ndarray, counts: np.ndarray, steps: int, convention: str) -> float:
    if convention == "uniad":
        return float(per_step[steps - 1])
    # stp3: mean of per-step values up to the horizon, over the steps that have any sample counted; a NaN of
    # counted samples (a non-finite plan) stays NaN instead of being skipped like an empty step
    counted = per_step[:steps][np.asarray(counts)[:steps] > 0]
    return float(counted.mean()) if counted.size else float("nan")


def _ratio(numerator: np.ndarray, denominator: np.ndarray) -> np.ndarray:
    numerator, denominator = np.asarray(numerator, dtype=np.float64), np.asarray(denominator, dtype=np.float64)
    out = np.full(numerator.shape, np.nan)
    np.divide(numerator, denominator, out=out, where=denominator > 0)
    return out
