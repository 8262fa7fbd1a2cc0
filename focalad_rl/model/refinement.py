"""PlanRefinement: a small head that adjusts the part of FocalAD's plan the tracker executes.

The plan is re-issued every 0.5 s and the tracker only executes its first 0.5 s, which depends on the first two
waypoints alone. PPO therefore acts on a low-dimensional *refinement* of the plan rather than on its 12
coordinates (issue #15: 0.94 of the 1.03 nats that moved per iteration were in waypoints 2–5, which never reach
the simulator). A refinement is, per decision,

    acceleration   a  (m/s², in :data:`REFINEMENT_BOUNDS`): added to the plan as ½ a t² along x,
    lateral_offset d  (m): added as d · t / 3 along y, a drift of d over the 3 s horizon (±4 m: a lane change),

both of which move waypoints 0 and 1 (so every dimension changes the simulator). The head reads the backbone's
ELAI features and the plan itself and writes a mean refinement (zero at initialisation: the refined plan is then
exactly the pretrained plan), a state-independent log σ, and corrections to the plan-mode logits (zero at
initialisation too; a one-mode checkpoint has nothing to correct).

    head = PlanRefinement(feature_dim=64, plan_modes=1, dims=("acceleration",))
    mean, logits, log_std = head(out["plan_traj"], out["plan_logits"], *(out[k] for k in FEATURE_KEYS))
    waypoints = executed_waypoints(out["plan_traj"], logits.argmax(-1), mean, head.dims)   # [B, 12]
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn

from focalad_rl import scene as S
from focalad_rl.action import X_RANGE, Y_RANGE
from focalad_rl.model.executed_distribution import ExecutedPlanDistribution

#: what each refinement dimension means and its range (units: m/s², m)
REFINEMENT_BOUNDS: dict[str, tuple[float, float]] = {"acceleration": (-12.0, 3.0), "lateral_offset": (-4.0, 4.0)}
REFINEMENT_DIMS = tuple(REFINEMENT_BOUNDS)
#: the backbone outputs the head (and the PPO critic) read, each [..., D]
FEATURE_KEYS = ("h_ego_prime", "c_ego", "topk_aggregate", "ego_feature")
LOG_STD_BOUNDS = (-5.0, 2.0)  # log of the refinement's units: entropy bonuses cannot blow σ up
PLAN_SCALE = 30.0  # m: plan coordinates enter the head divided by this (a 3 s plan at 10 m/s is ~1)
_TIMES = tuple(S.POLICY_DT * (i + 1) for i in range(S.PLAN_STEPS))  # s: 0.5 … 3.0
_HORIZON = _TIMES[-1]


def check_dims(dims: Sequence[str]) -> tuple[str, ...]:
    """``dims`` as a tuple, or ``ValueError`` naming the unknown or repeated one."""
    dims = tuple(dims)
    for dim in dims:
        if dim not in REFINEMENT_BOUNDS:
            raise ValueError(f"refinement dimension {dim!r} is not one of {', '.join(REFINEMENT_DIMS)}")
    if len(set(dims)) != len(dims) or not dims:
        raise ValueError(f"refinement dimensions must be distinct and at least one, got {list(dims)}")
    return dims


def refinement_bounds(dims: Sequence[str]) -> tuple[torch.Tensor, torch.Tensor]:
    """(low [R], high [R]) of the refinement box for ``dims``."""
    low = torch.tensor([REFINEMENT_BOUNDS[d][0] for d in dims])
    high = torch.tensor([REFINEMENT_BOUNDS[d][1] for d in dims])
    return low, high


def refine_plan(plan: torch.Tensor, refinement: torch.Tensor, dims: Sequence[str]) -> torch.Tensor:
    """The plan [..., 6, 2] (ego frame, m) moved by ``refinement`` [..., R] (one value per entry of ``dims``).

    Forward positions never decrease and never go behind the ego: braking past a standstill stands still.
    """
    times = plan.new_tensor(_TIMES)  # [6]
    x, y = plan[..., 0], plan[..., 1]
    for i, dim in enumerate(dims):
        value = refinement[..., i:i + 1]
        if dim == "acceleration":
            x = x + 0.5 * value * times.square()
        else:
            y = y + value * times / _HORIZON
    x = torch.cummax(x.clamp_min(0.0), dim=-1).values  # a car that brakes to a stop does not reverse
    return torch.stack([x, y], dim=-1)


def executed_waypoints(plan_traj: torch.Tensor, mode: torch.Tensor, refinement: torch.Tensor,
                       dims: Sequence[str]) -> torch.Tensor:
    """[..., 12] the env action: mode ``mode`` [...] of plan_traj [..., Kp, 6, 2], refined, clamped into the box."""
    index = mode.long()[..., None, None, None].expand(*mode.shape, 1, *plan_traj.shape[-2:])
    chosen = plan_traj.gather(-3, index).squeeze(-3)  # [..., 6, 2]
    refined = refine_plan(chosen, refinement, dims)
    low = refined.new_tensor([X_RANGE[0], Y_RANGE[0]])
    high = refined.new_tensor([X_RANGE[1], Y_RANGE[1]])
    return torch.maximum(torch.minimum(refined, high), low).flatten(-2)


class PlanRefinement(nn.Module):
    """The refinement policy head.

    Args:
        feature_dim: D of the backbone's features (``FocalAD.feature_dim``).
        plan_modes: Kp, the number of plan modes (the head corrects their logits).
        dims: which refinement dimensions to act on (a subset of :data:`REFINEMENT_DIMS`, in this order).
        hidden_dim: width of the two tanh hidden layers.
        init_std: initial σ per dimension, in that dimension's units.

    ``forward(plan_traj [..., Kp, 6, 2], plan_logits [..., Kp], *features [..., D] in FEATURE_KEYS order)``
    returns (mean [..., R], logits [..., Kp], log_std [R]).
    """

    def __init__(self, feature_dim: int, plan_modes: int, dims: Sequence[str] = ("acceleration",),
                 hidden_dim: int = 128, init_std: Sequence[float] | None = None):
        super().__init__()
        self.dims = check_dims(dims)
        self.plan_modes = int(plan_modes)
        self.hidden_dim = int(hidden_dim)
        inputs = feature_dim * len(FEATURE_KEYS) + self.plan_modes * S.PLAN_STEPS * 2
        self.net = nn.Sequential(nn.Linear(inputs, hidden_dim), nn.Tanh(), nn.Linear(hidden_dim, hidden_dim),
                                 nn.Tanh(), nn.Linear(hidden_dim, len(self.dims) + self.plan_modes))
        nn.init.zeros_(self.net[-1].weight)  # start exactly at the pretrained plan and mode choice
        nn.init.zeros_(self.net[-1].bias)
        init_std = [1.0] * len(self.dims) if init_std is None else list(init_std)
        if len(init_std) != len(self.dims) or min(init_std) <= 0:
            raise ValueError(f"PlanRefinement: init_std {init_std} must give one positive σ per dimension "
                             f"{list(self.dims)}")
        self.log_std = nn.Parameter(torch.tensor([math.log(s) for s in init_std]))

    def spec(self) -> dict:
        """What rebuilds this head (stored in a checkpoint's meta)."""
        return {"dims": list(self.dims), "plan_modes": self.plan_modes, "hidden_dim": self.hidden_dim}

    def forward(self, plan_traj: torch.Tensor, plan_logits: torch.Tensor, *features: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        plan = (plan_traj / PLAN_SCALE).flatten(-3)
        raw = self.net(torch.cat([*features, plan], dim=-1))
        mean, logit_delta = raw[..., :len(self.dims)], raw[..., len(self.dims):]
        return mean, plan_logits + logit_delta, self.log_std.clamp(*LOG_STD_BOUNDS)

    def distribution(self, outputs) -> ExecutedPlanDistribution:
        """The policy at the backbone ``outputs`` (a mapping with plan_traj, plan_logits and FEATURE_KEYS)."""
        mean, logits, log_std = self(outputs["plan_traj"], outputs["plan_logits"], *(outputs[k] for k in FEATURE_KEYS))
        low, high = refinement_bounds(self.dims)
        return ExecutedPlanDistribution(logits, mean, log_std, low, high)

    def waypoints(self, plan_traj: torch.Tensor, choice: torch.Tensor) -> torch.Tensor:
        """[..., 12] the env action for ``choice`` [..., 1 + R] (mode, refinement) of plan_traj [..., Kp, 6, 2]."""
        return executed_waypoints(plan_traj, choice[..., 0].round(), choice[..., 1:], self.dims)
