"""The ego vehicle: tracks the policy's trajectory, or lets the privileged expert drive.

``EgoVehicle`` is an IDM/MOBIL vehicle (so the expert can reuse highway-env's lane-change logic) whose ``act``
does one of two things every simulation step:

- ``driver == "policy"``: follow the current plan with :func:`focalad_rl.envs.tracker.track`;
- ``driver == "expert"``: IDM/MOBIL hardened as described in :mod:`focalad_rl.envs.expert`.
"""

from __future__ import annotations

import numpy as np
from highway_env.vehicle.kinematics import Vehicle

from focalad_rl.constants import MAX_BRAKING
from focalad_rl.envs import expert
from focalad_rl.envs.numeric import clip_value
from focalad_rl.envs.road import TrafficVehicle
from focalad_rl.envs.tracker import PlanReference, track


class EgoVehicle(TrafficVehicle):
    """The controlled vehicle of every suite scenario."""

    POLITENESS = 0.1
    TIME_WANTED = 1.5
    COMFORT_ACC_MIN = -4.0

    def __init__(self, road, position, heading: float = 0, speed: float = 0, **kwargs):
        super().__init__(road, position, heading, speed, **kwargs)
        self.driver = "policy"
        self.main_lanes = None  # lane indices the expert may use (never the on-ramp)
        self.reference: PlanReference | None = None
        self.plan_elapsed = 0.0
        self.lapse_acceleration: float | None = None  # set by the env during an expert lapse (m/s²)

    def set_plan(self, waypoints_world: np.ndarray) -> None:
        """Start following ``waypoints_world`` [6, 2] (world frame, m, 0.5 s apart) from now."""
        self.reference = PlanReference(waypoints_world, self.position.copy(), self.velocity.copy())
        self.plan_elapsed = 0.0
        # other drivers' lane-change logic reads target_lane_index: announce the lane the plan ends in
        lane = self.road.network.get_closest_lane_index(np.asarray(waypoints_world[-1], dtype=float), self.heading)
        if self.main_lanes is None or lane in self.main_lanes:
            self.target_lane_index = lane

    def act(self, action=None) -> None:
        if self.crashed:
            return
        if self.driver == "expert":
            self._expert_act()
            return
        if self.reference is None:  # no plan yet: keep the current speed and heading
            Vehicle.act(self, {"steering": 0.0, "acceleration": 0.0})
            return
        steering, acceleration = track(self.reference, self.plan_elapsed, self.position, self.heading,
                                       self.speed, self.LENGTH, 1 / self.road_frequency)
        Vehicle.act(self, {"steering": steering, "acceleration": acceleration})

    def step(self, dt: float) -> None:
        super().step(dt)
        self.plan_elapsed += dt

    @property
    def road_frequency(self) -> float:
        return getattr(self, "simulation_frequency", 10)

    # --- expert --------------------------------------------------------------------------------------------
    def change_lane_policy(self) -> None:
        if self.lane_index != self.target_lane_index and expert.lane_change_unsafe(self, self.target_lane_index):
            self.target_lane_index = self.lane_index  # abort: the target lane's follower is closing in
            return
        super().change_lane_policy()
        if self.main_lanes is not None and self.target_lane_index not in self.main_lanes:
            self.target_lane_index = self.lane_index

    def mobil(self, lane_index) -> bool:
        if self.main_lanes is not None and lane_index not in self.main_lanes:
            return False
        return super().mobil(lane_index) and not expert.lane_change_unsafe(self, lane_index)

    def _expert_act(self) -> None:
        self.follow_road()
        lapse = self.lapse_acceleration  # inattentive: hold the lane and one acceleration, ignore leaders
        if self.enable_lane_change and lapse is None:
            self.change_lane_policy()
        steering = float(clip_value(self.steering_control(self.target_lane_index), -self.MAX_STEERING_ANGLE,
                                    self.MAX_STEERING_ANGLE))
        if lapse is not None:
            Vehicle.act(self, {"steering": steering, "acceleration": lapse})
            return
        acceleration = np.inf
        for lane_index in {self.lane_index, self.target_lane_index}:
            leader, gap = expert.corridor_leader(self, lane_index)
            idm = self.acceleration(ego_vehicle=self, front_vehicle=leader)
            emergency = expert.emergency_acceleration(self, leader, gap)
            acceleration = min(acceleration, idm, emergency if emergency is not None else np.inf)
        acceleration = float(clip_value(acceleration, -MAX_BRAKING, self.COMFORT_ACC_MAX))
        Vehicle.act(self, {"steering": steering, "acceleration": acceleration})

