"""The imitation objective: motion WTA + FLA + planning WTA (+ optional score supervision), as named scalars."""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDict

from focalad_rl.lane_relation import adjacent_rear, in_lane_leader
from focalad_rl.losses.config import LossConfig
from focalad_rl.losses.fla import fla_loss
from focalad_rl.losses.score import score_bce
from focalad_rl.losses.wta import masked_mean, wta_loss

#: keys of the dict :func:`imitation_loss` returns (all scalar tensors; only "total" is meant for backward)
LOSS_KEYS = ("total", "motion", "motion_cls", "fla", "plan", "plan_cls", "score", "motion_min_ade",
             "plan_min_ade", "agents_supervised")

#: which entry count normalises each mean term (the order of the counts given to ``count_mean``)
_COUNTED_BY = {"motion": 0, "motion_cls": 0, "plan": 1, "plan_cls": 1, "fla": 2}


def score_target(scene: TensorDict, target: str) -> torch.Tensor:
    """[B, N] in [0, 1]: the ``critical`` labels; with ``"critical_or_leader"`` also 1 for the in-lane leader
    (:func:`focalad_rl.lane_relation.in_lane_leader`): the car the expert follows is rarely "critical" in nominal
    data (a 1.5 s gap scores 0.25), so without it ELAI had no signal to select its leader; with
    ``"critical_leader_or_rear"`` also 1 for the nearest car behind in each next lane
    (:func:`focalad_rl.lane_relation.adjacent_rear`): the car a lane change must respect, which otherwise gets
    almost no attention although ELAI usually keeps it in its top-k."""
    critical = scene.get("critical")
    if target == "critical":
        return critical
    agents_now, ego_now = scene.get("agents")[..., -1, :], scene.get("ego_hist")[..., -1, :]
    present, ego_status = scene.get("agents_valid")[..., -1], scene.get("ego_status")
    marked = in_lane_leader(agents_now, present, ego_status, ego_now[..., 6])
    if target == "critical_leader_or_rear":
        marked = marked | adjacent_rear(agents_now, present, ego_status, ego_now[..., 6])
    return torch.maximum(critical.to(agents_now.dtype), marked.to(agents_now.dtype))


def imitation_loss(output: TensorDict, scene: TensorDict, config: LossConfig | None = None,
                   count_mean: Callable[[torch.Tensor], torch.Tensor] | None = None
                   ) -> dict[str, torch.Tensor]:
    """Imitation loss of a FocalAD ``output`` against the ground truth in ``scene`` (batch [B]).

    Reads from ``output``: motion_traj [B, N, Km, 12, 2], motion_logits [B, N, Km], plan_traj [B, Kp, 6, 2],
    plan_logits [B, Kp], scores [B, N], topk_index [B, k], topk_valid [B, k]. From ``scene``: agents_future
    [B, N, 12, 5] (x, y used), agents_future_valid [B, N, 12], agents_valid [B, N, H], ego_future [B, 6, 3]
    (x, y used), ego_future_valid [B, 6], critical [B, N] (only when config.score > 0).

    An agent is supervised when it is present now (the model cannot anchor a prediction for an agent it does
    not see) and has at least one valid future step; motion losses average over supervised agents, plan losses
    over samples with a valid ego future step. Every term is 0, never NaN, when nothing qualifies.

    Data-parallel training passes ``count_mean`` (:func:`focalad_rl.distributed.mean_over_ranks`): it maps
    this rank's entry counts [4] (supervised agents, plan samples, FLA samples, present agents) to their mean
    over the ranks, and every mean term is rescaled by local / mean count. The average of the ranks' terms
    (what DDP does to their gradients) is then the mean over the whole global batch, not a mean of per-rank
    means, which would weigh an entry by how many others its rank happened to get. ``agents_supervised``
    stays this rank's count.

    Returns:
        dict with LOSS_KEYS: total (weighted sum), motion (WTA regression), motion_cls, fla, plan, plan_cls,
        score (BCE of sigmoid(scores) vs critical, present agents; weighted into total only if config.score > 0),
        and detached diagnostics motion_min_ade / plan_min_ade (m) and agents_supervised (count).
    """
    config = config or LossConfig()
    reg_kwargs = {"regression": config.regression, "smooth_l1_beta": config.smooth_l1_beta}
    present = scene.get("agents_valid")[..., -1]
    future_valid = scene.get("agents_future_valid") & present.unsqueeze(-1)
    motion = wta_loss(output.get("motion_traj"), output.get("motion_logits"),
                      scene.get("agents_future")[..., :2], future_valid, **reg_kwargs)
    plan = wta_loss(output.get("plan_traj"), output.get("plan_logits"), scene.get("ego_future")[..., :2],
                    scene.get("ego_future_valid"), **reg_kwargs, cls_temperature=config.plan_cls_temperature)
    scores = output.get("scores")
    fla, focal = fla_loss(motion.reg, motion.has_target, scores, output.get("topk_index"), output.get("topk_valid"),
                      detach=config.detach_fla_weights)
    losses = {
        "motion": masked_mean(motion.reg, motion.has_target),
        "motion_cls": masked_mean(motion.cls, motion.has_target),
        "fla": fla,
        "plan": masked_mean(plan.reg, plan.has_target),
        "plan_cls": masked_mean(plan.cls, plan.has_target),
    }
    scale = scores.new_ones(4)
    if count_mean is not None:
        fla_samples = (focal.sum(-1) > 0).sum()  # rows with an eligible top-k agent: their weights sum to 1
        counts = torch.stack([motion.has_target.sum(), plan.has_target.sum(), fla_samples,
                              present.sum()]).to(scores.dtype)
        scale = counts / count_mean(counts).clamp_min(1e-12)  # 0 where this rank has no entries (term 0 too)
        losses = {k: v * scale[_COUNTED_BY[k]] for k, v in losses.items()}
    if config.score > 0:
        losses["score"] = score_bce(scores, score_target(scene, config.score_target), present) * scale[3]
    elif "critical" in scene:
        with torch.no_grad():  # still logged, so its curve exists before anyone switches it on
            losses["score"] = score_bce(scores, score_target(scene, config.score_target), present) * scale[3]
    else:
        losses["score"] = scores.new_zeros(())
    total = (config.motion * losses["motion"] + config.motion_cls * losses["motion_cls"]
             + config.fla * losses["fla"] + config.plan * losses["plan"]
             + config.plan_cls * losses["plan_cls"])
    if config.score > 0:
        total = total + config.score * losses["score"]
    with torch.no_grad():
        diagnostics = {"motion_min_ade": masked_mean(motion.min_ade, motion.has_target) * scale[0],
                       "plan_min_ade": masked_mean(plan.min_ade, plan.has_target) * scale[1],
                       "agents_supervised": motion.has_target.sum().to(scores.dtype)}
    return {"total": total, **losses, **diagnostics}
