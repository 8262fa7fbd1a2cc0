"""Greedy centre-distance matching of predicted agents to ground-truth agents (nuScenes detection style).

Predictions are visited in order of decreasing confidence; each takes the nearest still-unmatched ground-truth
agent whose centre lies strictly within the threshold. This is the matching behind SparseDrive's (and ViP3D's)
EPA. In focalad-rl the "predictions" are the observed agent slots, so matching is mostly the identity; the
general form keeps the metric honest when slots and ground truth disagree.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from focalad_rl.metrics.arrays import as_bool_array, as_float_array

MATCH_THRESHOLD_M = 2.0  # centre distance, SparseDrive / ViP3D


def greedy_match(pred_xy: Any, pred_score: Any, gt_xy: Any, pred_valid: Any = None, gt_valid: Any = None,
                 threshold: float = MATCH_THRESHOLD_M) -> np.ndarray:
    """Match predictions to ground truth, one sample.

    Args:
        pred_xy: [P, 2] predicted centres (m).
        pred_score: [P] confidences; higher is matched first, ties in index order.
        gt_xy: [G, 2] ground-truth centres (m).
        pred_valid: [P] bool, default all true; invalid predictions stay unmatched.
        gt_valid: [G] bool, default all true; invalid ground truth is never matched.
        threshold: metres; a match needs centre distance < threshold.

    Returns:
        [P] int64: the matched ground-truth index per prediction, -1 if unmatched or invalid.
    """
    pred = as_float_array(pred_xy)[..., :2]
    gt = as_float_array(gt_xy)[..., :2]
    score = as_float_array(pred_score)
    p_ok = np.ones(len(pred), bool) if pred_valid is None else as_bool_array(pred_valid)
    g_free = np.ones(len(gt), bool) if gt_valid is None else as_bool_array(gt_valid).copy()
    distance = np.linalg.norm(pred[:, None, :] - gt[None, :, :], axis=-1)  # [P, G]
    match = np.full(len(pred), -1, dtype=np.int64)
    for i in np.argsort(-score, kind="stable"):
        if not p_ok[i] or not g_free.any():
            continue
        candidates = np.where(g_free, distance[i], np.inf)
        j = int(np.argmin(candidates))
        if candidates[j] < threshold:
            match[i] = j
            g_free[j] = False
    return match


def greedy_match_batch(pred_xy: Any, pred_score: Any, gt_xy: Any, pred_valid: Any = None, gt_valid: Any = None,
                       threshold: float = MATCH_THRESHOLD_M) -> np.ndarray:
    """:func:`greedy_match` over a batch: [B, P, 2], [B, P], [B, G, 2], [B, P], [B, G] → [B, P] int64."""
    pred = as_float_array(pred_xy)
    score = as_float_array(pred_score)
    gt = as_float_array(gt_xy)
    batch, n_pred, n_gt = pred.shape[0], pred.shape[1], gt.shape[1]
    p_ok = np.ones((batch, n_pred), bool) if pred_valid is None else as_bool_array(pred_valid)
    g_ok = np.ones((batch, n_gt), bool) if gt_valid is None else as_bool_array(gt_valid)
    out = np.full((batch, n_pred), -1, dtype=np.int64)
    for b in range(batch):
        out[b] = greedy_match(pred[b], score[b], gt[b], p_ok[b], g_ok[b], threshold)
    return out
