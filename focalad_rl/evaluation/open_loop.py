"""Open-loop evaluation: run a FocalAD model over a dataset split and aggregate the paper's metrics exactly.

Planning (SparseDrive protocol, both conventions), motion (minADE/minFDE/MR/EPA) and ELAI's top-k recall of
critical agents are accumulated as sums and counts over the whole split, never as means of batch means.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict

from focalad_rl.checkpoint import check_finite_outputs
from focalad_rl.lane_relation import in_lane_leader
from focalad_rl.losses.score import topk_hits
from focalad_rl.metrics import planning_errors, planning_sums, scene_motion_sums
from focalad_rl.model import FocalAD
from focalad_rl.model.refinement import PlanRefinement

CRITICAL_THRESHOLD = 0.5  # critical label at or above which an agent counts as critical for top-k recall


#: outputs the metrics read; any NaN/inf among them stops the evaluation (a broken model is never scored)
SCORED_OUTPUTS = ("plan_traj", "plan_logits", "motion_traj", "motion_logits")


@torch.inference_mode()
def evaluate_open_loop(model: FocalAD, data, batch_size: int = 256, device: str | torch.device = "cpu",
                       source: str = "model", refinement: PlanRefinement | None = None) -> dict[str, float]:
    """Metrics of ``model`` on ``data`` (a contract TensorDict [S] or a ``ShardedSplit``).

    The plan scored is the argmax mode's; with a fine-tuned ``refinement`` head it is the plan the policy
    executes (corrected mode argmax, refined by the head's mean), so open loop re-scores what closed loop drives.

    Returns a flat dict: ``planning.stp3.*`` and ``planning.uniad.*`` (l2_1s … collision_avg; L2 in m,
    collision as a fraction), ``motion.*`` (min_ade, min_fde m; miss_rate, epa), ``topk_recall`` (critical
    agents), ``leader_recall`` (the in-lane leader within 60 m) and ``samples``. Raises :class:`focalad_rl.checkpoint.CheckpointError` naming ``source`` (e.g. the checkpoint
    directory) when an output in :data:`SCORED_OUTPUTS` is NaN/inf.
    """
    model.eval()
    count = len(data) if not isinstance(data, TensorDict) else int(data.batch_size[0])
    plan_total = motion_total = None
    hits = critical = leader_hits = leaders = 0.0
    for start in range(0, count, batch_size):
        index = torch.arange(start, min(start + batch_size, count))
        batch: TensorDict = data[index].to(device)
        out = model(batch).to("cpu")
        check_finite_outputs(out, SCORED_OUTPUTS, f"{source} (samples {start}-{start + len(index) - 1})")
        batch = batch.to("cpu")
        if refinement is None:
            scored = out["plan_traj"][torch.arange(len(index)), out["plan_logits"].argmax(-1)]
        else:
            dist = refinement.distribution(out, batch)
            refined = refinement.action(dist, out["plan_traj"], dist.deterministic)
            scored = refined.reshape(len(index), -1, 2)
        errors = planning_errors(scored,
                                 batch["ego_future"], batch["ego_future_valid"], batch["agents_future"],
                                 batch["agents_future_valid"])
        plan = planning_sums(errors)
        plan_total = plan if plan_total is None else plan_total + plan
        motion = scene_motion_sums(out["motion_traj"], batch["agents"], batch["agents_valid"],
                                   batch["agents_future"], batch["agents_future_valid"],
                                   confidence=out["motion_logits"].softmax(-1).amax(-1))
        motion_total = motion if motion_total is None else motion_total + motion
        h, c = topk_hits(out["topk_index"], out["topk_valid"], batch["critical"], CRITICAL_THRESHOLD)
        hits, critical = hits + float(h), critical + float(c)
        leader = in_lane_leader(batch["agents"][:, :, -1], batch["agents_valid"][:, :, -1], batch["ego_status"],
                                batch["ego_hist"][:, -1, 6])
        h, c = topk_hits(out["topk_index"], out["topk_valid"], leader.float(), CRITICAL_THRESHOLD)
        leader_hits, leaders = leader_hits + float(h), leaders + float(c)
    if plan_total is None:
        raise ValueError("open-loop evaluation got an empty dataset")
    result: dict[str, float] = {"samples": float(count)}
    for convention in ("stp3", "uniad"):
        for key, value in plan_total.metrics(convention).items():
            result[f"planning.{convention}.{key}"] = float(value)
    for key, value in motion_total.metrics().items():
        result[f"motion.{key}"] = float(value)
    result["topk_recall"] = hits / critical if critical > 0 else float("nan")
    result["critical_agents"] = critical
    # ELAI's top-k recall of the in-lane leader within 60 m: does it select the car the ego follows (nan for the
    # no-ELAI baseline's placeholder picks would be misleading, so it reads 0 there: topk_valid is all false)
    result["leader_recall"] = leader_hits / leaders if leaders > 0 else float("nan")
    result["leaders"] = leaders
    return result
