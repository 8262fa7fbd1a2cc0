"""PlanModeAction: the env-side half of the exact actor — the policy acts in 13 dims, the env executes 12.

The actor's action is ``[12 waypoints, k]`` (see :mod:`focalad_rl.algos.plan_distribution`). This transform,
modelled on torchrl's ``DiscreteActionProjection``, widens the env's action spec to 13 entries (the last one a
plan mode index in [0, Kp-1]) and, on the way into the base env, hands it only the first 12. torchrl's
``TransformedEnv._step`` applies the inverse to a shallow copy, so the collected tensordict keeps the full
13-vector: its first 12 entries are exactly what the env executed, and the 13th is the mode the log-prob needs.

    env = FinetuneEnvFactory("focalad/adversarial-v0", {"duration": 3.0})()  # GymWrapper + PlanModeAction(6) + ...
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Bounded, Composite
from torchrl.envs import Transform

from focalad_rl.algos.plan_distribution import ACTION_DIM, WAYPOINT_DIM


class PlanModeAction(Transform):
    """Append the plan mode index to the action spec; strip it before the base env steps.

    Args:
        plan_modes: Kp, the number of plan modes (the last action entry lies in [0, Kp-1]).
        action_key: the action entry of the env.
    """

    def __init__(self, plan_modes: int, action_key: NestedKey = "action"):
        if plan_modes < 1:
            raise ValueError(f"PlanModeAction: plan_modes must be >= 1, got {plan_modes}")
        super().__init__(in_keys=[], out_keys=[], in_keys_inv=[action_key], out_keys_inv=[action_key])
        self.plan_modes = plan_modes
        self.action_key = action_key

    def _inv_apply_transform(self, action: torch.Tensor) -> torch.Tensor:
        if action.shape[-1] != ACTION_DIM:
            raise ValueError(f"PlanModeAction: action has {action.shape[-1]} entries, expected {ACTION_DIM} "
                             f"({WAYPOINT_DIM} waypoint coordinates, then the plan mode)")
        return action[..., :WAYPOINT_DIM]

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return next_tensordict  # observations pass through; only the action changes, on the inverse path

    def transform_input_spec(self, input_spec: Composite) -> Composite:
        input_spec = input_spec.clone()
        key = ("full_action_spec", self.action_key)
        waypoints = input_spec[key]
        if waypoints.shape[-1] != WAYPOINT_DIM:
            raise ValueError(f"PlanModeAction: base env action has shape {list(waypoints.shape)}, "
                             f"expected [..., {WAYPOINT_DIM}]")
        lead = waypoints.shape[:-1]
        mode_low = torch.zeros(*lead, 1, dtype=waypoints.dtype, device=waypoints.device)
        mode_high = torch.full_like(mode_low, float(self.plan_modes - 1))
        input_spec[key] = Bounded(low=torch.cat([waypoints.space.low, mode_low], -1),
                                  high=torch.cat([waypoints.space.high, mode_high], -1),
                                  shape=(*lead, ACTION_DIM), dtype=waypoints.dtype, device=waypoints.device)
        return input_spec

    def __repr__(self) -> str:
        return f"{type(self).__name__}(plan_modes={self.plan_modes}, action_key={self.action_key!r})"
