"""Focal-Local-Agents loss (paper Sec. 3.2): L_FLA = Σ_{i ∈ top-k} w_i · L_motion(i), w = softmax of the scores.

Why the weights are detached by default: L_FLA is a convex combination of per-agent losses, so with gradients
into w the cheapest way to lower it is to move weight onto the agents that are already easy to predict (and
away from the hard, usually critical, ones) — the scores would learn "predictability", not interaction. With
``detach=True`` the scores only decide where motion supervision is focused; they are trained by the imitation
loss through the ELAI refinement (and by the optional critical-label supervision).

A top-k agent without any valid future step gets no weight: its L_motion(i) is 0 by construction, and keeping it
in the softmax would both dilute the others and, undetached, be the easiest place to dump weight.
"""

from __future__ import annotations

import torch


def fla_weights(scores: torch.Tensor, topk_index: torch.Tensor, eligible: torch.Tensor, detach: bool = True
                ) -> torch.Tensor:
    """Focal weights of the top-k agents.

    Args:
        scores: [B, N] interaction scores. topk_index: [B, k] int64.
        eligible: [B, k] bool, selected agent present and with a valid future.
        detach: stop gradients into the scores.

    Returns:
        w [B, k]: softmax of the eligible top-k scores, 0 elsewhere (a row with none eligible is all 0).
    """
    selected = scores.gather(-1, topk_index)
    if detach:
        selected = selected.detach()
    logits = selected.masked_fill(~eligible, float("-inf"))
    logits = logits.masked_fill(~eligible.any(-1, keepdim=True), 0.0)  # all -inf would softmax to NaN
    return torch.softmax(logits, dim=-1) * eligible.to(scores.dtype)


def fla_loss(agent_loss: torch.Tensor, has_target: torch.Tensor, scores: torch.Tensor, topk_index: torch.Tensor,
             topk_valid: torch.Tensor, detach: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
    """L_FLA, averaged over the samples that have at least one eligible top-k agent (0 if none has).

    Args:
        agent_loss: [B, N] per-agent motion regression loss L_motion(i) (0 where no target).
        has_target: [B, N] bool. scores: [B, N]. topk_index: [B, k] int64. topk_valid: [B, k] bool.
        detach: see the module docstring.

    Returns:
        (scalar loss, w [B, k] the focal weights used).
    """
    eligible = topk_valid & has_target.gather(-1, topk_index)
    w = fla_weights(scores, topk_index, eligible, detach)
    per_sample = (w * agent_loss.gather(-1, topk_index)).sum(-1)
    counted = eligible.any(-1).to(agent_loss.dtype)
    return (per_sample * counted).sum() / counted.sum().clamp_min(1.0), w
