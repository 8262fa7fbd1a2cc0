"""LossConfig: weights and switches of the imitation objective (motion WTA + FLA + planning WTA)."""

from __future__ import annotations

from dataclasses import dataclass

from focalad_rl.config import param

#: what ELAI's scores may be supervised with (losses/imitation.py: score_target)
SCORE_TARGETS = ("critical", "critical_or_leader", "critical_leader_or_rear")


@dataclass
class LossConfig:
    """total = motion·L_motion + motion_cls·L_motion_cls + fla·L_FLA + plan·L_plan + plan_cls·L_plan_cls
    + score·L_score (the last only when score > 0)."""

    motion: float = param(1.0, low=0.0, doc="weight of the winner-takes-all motion regression")
    motion_cls: float = param(0.5, low=0.0, doc="weight of the motion mode classification (CE to the winner)")
    fla: float = param(1.0, low=0.0, doc="weight of the Focal-Local-Agents loss")
    plan: float = param(1.0, low=0.0, doc="weight of the winner-takes-all plan regression")
    plan_cls: float = param(0.5, low=0.0, doc="weight of the plan mode classification")
    plan_cls_temperature: float = param(0.0, low=0.0, high=100.0,
                                        doc="m; 0 = plan-mode CE to the winner, > 0 = CE to softmax(-ADE / T) "
                                            "over the modes (a soft target: near-winner modes share the label)")
    score: float = param(0.0, low=0.0, doc="weight of the BCE of sigmoid(scores) vs the critical labels (0 = off)")
    score_target: str = param("critical", choices=SCORE_TARGETS,
                              doc="score supervision target: the criticality labels, those plus the in-lane leader, "
                                  "or those plus the leader and the nearest car behind in each next lane (30 m)")
    regression: str = param("smooth_l1", choices=("smooth_l1", "l2"), doc="per-step position loss")
    smooth_l1_beta: float = param(1.0, low=1e-6, doc="m, where smooth-L1 turns from quadratic to linear")
    detach_fla_weights: bool = param(True, doc="stop FLA gradients into the scores (see losses/fla.py)")
