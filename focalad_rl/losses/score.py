"""Interaction scores against the ``critical`` labels: an optional BCE supervision and the top-k recall metric."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from focalad_rl.losses.wta import masked_mean


def score_bce(scores: torch.Tensor, critical: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
    """BCE of sigmoid(scores) [B, N] against critical [B, N] in [0, 1], averaged over present agents (0 if none)."""
    # absent agents carry ABSENT_SCORE = -1e4; they are masked out, never fed as targets
    bce = F.binary_cross_entropy_with_logits(scores, critical.to(scores.dtype), reduction="none")
    return masked_mean(bce, present)


def topk_hits(topk_index: torch.Tensor, topk_valid: torch.Tensor, critical: torch.Tensor, threshold: float = 0.5
              ) -> tuple[torch.Tensor, torch.Tensor]:
    """(critical agents selected, critical agents) as int64 counts, for summing over many batches.

    Args:
        topk_index: [B, k] int64. topk_valid: [B, k] bool (invalid picks never count as hits).
        critical: [B, N] in [0, 1]; an agent is critical when critical >= threshold.
    """
    is_critical = critical >= threshold
    selected = torch.zeros_like(is_critical).scatter(-1, topk_index, topk_valid)
    return (selected & is_critical).sum(), is_critical.sum()


def topk_recall(topk_index: torch.Tensor, topk_valid: torch.Tensor, critical: torch.Tensor,
                threshold: float = 0.5) -> torch.Tensor:
    """Share of critical agents (critical >= threshold) that ELAI put in its top-k, over the whole batch.

    Returns a float scalar in [0, 1], NaN when the batch holds no critical agent (recall is undefined there;
    aggregate :func:`topk_hits` over batches instead of averaging recalls).
    """
    hits, total = topk_hits(topk_index, topk_valid, critical, threshold)
    if total == 0:
        return torch.tensor(float("nan"))
    return hits.double().div(total).float()
