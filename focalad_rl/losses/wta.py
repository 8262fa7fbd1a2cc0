"""Winner-takes-all trajectory loss: regress only the mode closest to the ground truth, classify that mode."""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F


class WTALoss(NamedTuple):
    """Per-trajectory results over leading dims [...] (e.g. [B, N] agents or [B] egos).

    reg: regression loss of the winning mode (0 where has_target is false). cls: cross-entropy of the logits to
    the winner (0 where no target). best_mode: int64 winner index. min_ade: the winner's ADE in m (0 where no
    target). has_target: bool, at least one valid future step.
    """

    reg: torch.Tensor
    cls: torch.Tensor
    best_mode: torch.Tensor
    min_ade: torch.Tensor
    has_target: torch.Tensor


def wta_loss(traj: torch.Tensor, logits: torch.Tensor, target: torch.Tensor, valid: torch.Tensor,
             regression: str = "smooth_l1", smooth_l1_beta: float = 1.0, cls_temperature: float = 0.0) -> WTALoss:
    """Winner-takes-all over K modes.

    The winner is the mode with the lowest ADE (mean Euclidean error over valid steps). Its regression loss is
    smooth-L1 (or squared L2, ``regression="l2"``) summed over x, y and averaged over the valid steps.

    Args:
        traj: [..., K, T, 2] predicted positions, m. logits: [..., K] mode logits.
        target: [..., T, 2] ground-truth positions, m. valid: [..., T] bool.
        regression: "smooth_l1" or "l2". smooth_l1_beta: m.
        cls_temperature: m. 0 = cross-entropy to the winner; > 0 = cross-entropy to softmax(-ADE / temperature)
            over the modes, so near-ties share the target instead of flipping it between samples.

    Returns:
        :class:`WTALoss` with [...]-shaped fields; no NaN even when nothing is valid.
    """
    mask = valid.to(traj.dtype)
    steps = mask.sum(-1)
    has_target = steps > 0
    denom = steps.clamp_min(1.0)
    target = target * mask.unsqueeze(-1)  # whatever sits in invalid steps never reaches the loss
    with torch.no_grad():  # choosing the winner needs no gradient (and ‖·‖ has none at 0)
        ade = ((traj - target.unsqueeze(-3)).norm(dim=-1) * mask.unsqueeze(-2)).sum(-1) / denom.unsqueeze(-1)
        min_ade, best_mode = ade.min(dim=-1)
    index = best_mode[..., None, None, None].expand(*best_mode.shape, 1, *traj.shape[-2:])
    chosen = traj.gather(-3, index).squeeze(-3)  # [..., T, 2]
    if regression == "smooth_l1":
        per_step = F.smooth_l1_loss(chosen, target, beta=smooth_l1_beta, reduction="none").sum(-1)
    elif regression == "l2":
        per_step = (chosen - target).square().sum(-1)
    else:
        raise ValueError(f"regression must be 'smooth_l1' or 'l2', got {regression!r}")
    reg = (per_step * mask).sum(-1) / denom
    if cls_temperature > 0:
        soft = torch.softmax(-ade / cls_temperature, dim=-1)
        cls = -(soft * torch.log_softmax(logits, dim=-1)).sum(-1).reshape(-1)
    else:
        cls = F.cross_entropy(logits.reshape(-1, logits.shape[-1]), best_mode.reshape(-1), reduction="none")
    keep = has_target.to(traj.dtype)
    return WTALoss(reg * keep, cls.view(best_mode.shape) * keep, best_mode, min_ade * keep, has_target)


def masked_mean(values: torch.Tensor, keep: torch.Tensor) -> torch.Tensor:
    """Mean of ``values`` over the entries where ``keep`` (bool, same shape) is true; 0 if there are none."""
    keep = keep.to(values.dtype)
    return (values * keep).sum() / keep.sum().clamp_min(1.0)
