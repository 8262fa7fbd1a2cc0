"""The trajectory action inside highway-env: 6 ego-frame waypoints, 0.5 s apart, tracked until the next decision.

The action itself (box, shape, validation) is the contract's, ``focalad_rl/action.py``; its names are
re-exported here. The waypoints are fixed in the world when the action arrives and
:class:`~focalad_rl.envs.ego.EgoVehicle` follows them at every simulation step.

Bad actions are refused with a ``ValueError`` naming the problem, never clipped silently: a wrong shape, a NaN or
inf, or a waypoint outside the box.
"""

from __future__ import annotations

from gymnasium import spaces
from highway_env.envs.common.action import ActionType

from focalad_rl import scene as S
from focalad_rl.action import ACTION_SHAPE, X_RANGE, Y_RANGE, check_trajectory, trajectory_space
from focalad_rl.envs.ego import EgoVehicle

__all__ = ["ACTION_SHAPE", "X_RANGE", "Y_RANGE", "TrajectoryAction", "check_trajectory", "trajectory_space"]


class TrajectoryAction(ActionType):
    """highway-env ActionType for the ego-frame trajectory."""

    def __init__(self, env, **kwargs) -> None:
        super().__init__(env)

    def space(self) -> spaces.Space:
        return trajectory_space()

    @property
    def vehicle_class(self):
        return EgoVehicle

    def act(self, action) -> None:
        ego = self.controlled_vehicle
        if getattr(ego, "driver", "policy") == "expert":
            return
        waypoints = check_trajectory(action)
        world = S.ego_to_world(waypoints, ego.position, ego.heading)
        ego.set_plan(world)
