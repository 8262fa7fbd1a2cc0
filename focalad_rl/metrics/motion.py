"""Open-loop motion-prediction metrics: minADE, minFDE, miss rate and EPA, as SparseDrive reports them.

Predictions are K-mode trajectories (6 modes, 12 steps of 0.5 s) in the ego frame, as absolute positions (m).

* minADE: min over modes of the mean displacement over the valid future steps.
* minFDE: min over modes of the displacement at the last valid step.
* MR (miss rate): an agent is missed when min over modes of (max over valid steps of the displacement) > 2 m.

Non-finite predictions never pass: a NaN/inf displacement counts as a miss and never as an EPA true positive,
and it makes minADE/minFDE NaN (so the sums show it) instead of vanishing.
* EPA (end-to-end prediction accuracy, ViP3D / SparseDrive): predictions are matched to ground-truth agents by
  greedy centre distance (< 2 m, :mod:`focalad_rl.metrics.matching`); EPA = (N_traj_TP - 0.5 N_FP) / N_GT with
  N_traj_TP the matched pairs whose minFDE < 2 m and N_FP the unmatched predictions.

minADE / minFDE / MR are computed over matched pairs (SparseDrive evaluates true positives only). For exact
dataset aggregation, :func:`motion_sums` returns a :class:`MotionSums` (sums and counts, merged with ``+``);
:meth:`MotionSums.metrics` reduces at the end.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from focalad_rl.metrics.arrays import as_bool_array, as_float_array
from focalad_rl.metrics.matching import MATCH_THRESHOLD_M, greedy_match_batch

MISS_THRESHOLD_M = 2.0
EPA_TRAJECTORY_THRESHOLD_M = 2.0  # minFDE under which a matched pair is a trajectory true positive
EPA_FALSE_POSITIVE_WEIGHT = 0.5


def motion_errors(pred: Any, gt_future: Any, gt_valid: Any, miss_threshold: float = MISS_THRESHOLD_M
                  ) -> dict[str, np.ndarray]:
    """Per-agent best-mode errors for predictions aligned one-to-one with ground truth.

    Args:
        pred: [..., K, T, 2] predicted positions per mode (m).
        gt_future: [..., T, 2+] ground-truth positions (m); extra features (heading, size) are ignored.
        gt_valid: [..., T] bool.
        miss_threshold: metres.

    Returns:
        dict of [...] arrays: ``min_ade`` (m), ``min_fde`` (m), ``miss`` (bool), ``counted`` (bool: at least one
        valid step; the other values are 0 / false where not counted).
    """
    p = as_float_array(pred)[..., :2]
    gt = as_float_array(gt_future)[..., :2]
    valid = as_bool_array(gt_valid)
    displacement = np.linalg.norm(p - gt[..., None, :, :], axis=-1)  # [..., K, T]
    mask = valid[..., None, :]
    n_valid = valid.sum(axis=-1)
    counted = n_valid > 0
    ade = np.where(mask, displacement, 0.0).sum(axis=-1) / np.maximum(n_valid, 1)[..., None]
    last = valid.shape[-1] - 1 - np.argmax(valid[..., ::-1], axis=-1)  # index of the last valid step
    fde = np.take_along_axis(displacement, np.broadcast_to(last[..., None, None], (*displacement.shape[:-1], 1)),
                             axis=-1)[..., 0]
    worst = np.where(mask, displacement, 0.0).max(axis=-1)
    return {"min_ade": np.where(counted, ade.min(axis=-1), 0.0),
            "min_fde": np.where(counted, fde.min(axis=-1), 0.0),
            "miss": counted & ~(worst.min(axis=-1) <= miss_threshold),  # NaN is a miss, never a hit
            "counted": counted}


@dataclass(frozen=True)
class MotionSums:
    """Dataset sums for motion metrics; ``a + b`` merges two batches exactly.

    ``ade_sum``, ``fde_sum`` (m) and ``miss_count`` over ``agent_count`` matched agents; ``traj_tp_count``,
    ``fp_count`` and ``gt_count`` for EPA.
    """

    ade_sum: float = 0.0
    fde_sum: float = 0.0
    miss_count: int = 0
    agent_count: int = 0
    traj_tp_count: int = 0
    fp_count: int = 0
    gt_count: int = 0

    def __add__(self, other: MotionSums) -> MotionSums:
        return MotionSums(*(getattr(self, f) + getattr(other, f) for f in self.__dataclass_fields__))

    def metrics(self) -> dict[str, float]:
        """``{"min_ade", "min_fde", "miss_rate", "epa"}``: metres, metres, fraction, ratio; nan if nothing counted.

        EPA can be negative (many false positives) and is at most 1.
        """
        agents, gts = self.agent_count, self.gt_count
        return {"min_ade": self.ade_sum / agents if agents else float("nan"),
                "min_fde": self.fde_sum / agents if agents else float("nan"),
                "miss_rate": self.miss_count / agents if agents else float("nan"),
                "epa": epa(self.traj_tp_count, self.fp_count, gts)}


def epa(traj_tp_count: int, fp_count: int, gt_count: int, fp_weight: float = EPA_FALSE_POSITIVE_WEIGHT
        ) -> float:
    """EPA = (N_traj_TP - fp_weight * N_FP) / N_GT; nan when there is no ground truth."""
    return (traj_tp_count - fp_weight * fp_count) / gt_count if gt_count else float("nan")


def motion_sums(pred_xy: Any, pred_score: Any, pred_valid: Any, pred_trajs: Any, gt_xy: Any, gt_valid: Any,
                gt_future: Any, gt_future_valid: Any, match_threshold: float = MATCH_THRESHOLD_M,
                miss_threshold: float = MISS_THRESHOLD_M) -> MotionSums:
    """Match predictions to ground truth, then sum the motion and EPA terms over a batch.

    Args:
        pred_xy: [B, P, 2] predicted agents' current centres (m), used for matching.
        pred_score: [B, P] detection confidences (matching order).
        pred_valid: [B, P] bool.
        pred_trajs: [B, P, K, T, 2] predicted future positions per mode (m).
        gt_xy: [B, G, 2] ground-truth agents' current centres (m).
        gt_valid: [B, G] bool: the agent counts as ground truth (N_GT).
        gt_future: [B, G, T, 2+] ground-truth future positions (m).
        gt_future_valid: [B, G, T] bool.
        match_threshold, miss_threshold: metres.

    Returns:
        :class:`MotionSums` for the batch.
    """
    p_valid = as_bool_array(pred_valid)
    g_valid = as_bool_array(gt_valid)
    match = greedy_match_batch(pred_xy, pred_score, gt_xy, p_valid, g_valid, match_threshold)  # [B, P]
    matched = match >= 0
    b_index, p_index = np.nonzero(matched)
    g_index = match[b_index, p_index]
    errors = motion_errors(as_float_array(pred_trajs)[b_index, p_index],
                           as_float_array(gt_future)[b_index, g_index],
                           as_bool_array(gt_future_valid)[b_index, g_index], miss_threshold)
    counted = errors["counted"]
    traj_tp = counted & (errors["min_fde"] < EPA_TRAJECTORY_THRESHOLD_M)
    return MotionSums(ade_sum=float(errors["min_ade"][counted].sum()),
                      fde_sum=float(errors["min_fde"][counted].sum()),
                      miss_count=int(errors["miss"].sum()), agent_count=int(counted.sum()),
                      traj_tp_count=int(traj_tp.sum()), fp_count=int((p_valid & ~matched).sum()),
                      gt_count=int(g_valid.sum()))


def scene_motion_sums(motion_pred: Any, agents: Any, agents_valid: Any, agents_future: Any,
                      agents_future_valid: Any, confidence: Any = None) -> MotionSums:
    """:func:`motion_sums` for scene-contract tensors, where predictions are the observed agent slots.

    Predicted agents: slots present in the current (last history) frame, at their current position.
    Ground-truth agents: slots with at least one valid future step, at their current position (or their first
    valid future position when not observed now, so that an unobserved agent can still be missed).

    Args:
        motion_pred: [B, N, K, T, 2] predicted positions per mode (m, ego frame, absolute).
        agents: [B, N, H, 8] history (x, y first); agents_valid: [B, N, H] bool.
        agents_future: [B, N, T, 5]; agents_future_valid: [B, N, T] bool.
        confidence: [B, N] matching order, default all ones (index order).

    Returns:
        :class:`MotionSums`.
    """
    history = as_float_array(agents)
    observed = as_bool_array(agents_valid)[..., -1]
    future = as_float_array(agents_future)
    future_valid = as_bool_array(agents_future_valid)
    current = history[..., -1, :2]
    first_future = np.take_along_axis(future[..., :2], np.argmax(future_valid, axis=-1)[..., None, None], axis=-2)
    gt_xy = np.where(observed[..., None], current, first_future[..., 0, :])
    score = np.ones(observed.shape) if confidence is None else as_float_array(confidence)
    return motion_sums(current, score, observed, motion_pred, gt_xy, future_valid.any(axis=-1), future,
                       future_valid)


def motion_metrics(motion_pred: Any, agents: Any, agents_valid: Any, agents_future: Any, agents_future_valid: Any,
                   confidence: Any = None) -> dict[str, float]:
    """``{"min_ade", "min_fde", "miss_rate", "epa"}`` for one batch of scenes (see :func:`scene_motion_sums`)."""
    return scene_motion_sums(motion_pred, agents, agents_valid, agents_future, agents_future_valid,
                             confidence).metrics()
