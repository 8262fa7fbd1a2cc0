"""``fast_class``: vehicle subclasses whose pure helpers skip NumPy overhead, with bit-identical results.

Scalar ``np.clip`` and tiny temporary arrays cost microseconds each. The replacements restate the stock code
operation for operation, differing only where the result provably cannot change:

* :func:`clip_scalar` for ``np.clip`` (same value, NaN, signed zero and type) in ``steering_control``,
  ``IDMVehicle.act`` and ``IDMVehicle.acceleration``;
* ``direction``/``velocity`` memoised on the identity of the (immutable) heading/speed objects;
* ``Vehicle.step``/``IDMVehicle.step`` integrating the position per component (the same float64 products
  and sums the array expression performs, in the same order).

Transcendental functions stay NumPy ufunc calls (SIMD builds may round differently from ``math``). A
replacement is installed only where the class still inherits the stock method, and everything else is called
through ``self``, so user overrides (``desired_gap``, ``change_lane_policy``, ``on_state_update``...) apply.
"""

from __future__ import annotations

import numpy as np
from highway_env import utils
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import RoadObject

from focalad_rl.envs.fast_subclass import derive_fast_subclass, inherited_after

_FLOAT_TYPES = (float, np.float64)
_BOUND_TYPES = (int, float, np.float64)
_NUMBER_TYPES = (int, float, np.float64)


def clip_scalar(value, lower, upper):
    """``np.clip(value, lower, upper)`` for a float value: same value, NaN and signed zero, as ``np.float64``.

    Anything else (ints, arrays, float32 bounds: their result dtype differs) goes to ``np.clip`` itself.
    """
    if type(value) in _FLOAT_TYPES and type(lower) in _BOUND_TYPES and type(upper) in _BOUND_TYPES:
        # NumPy keeps `value` on ties (so -0.0 survives a 0 bound) and propagates NaN; so do max/min with it first.
        clipped = max(value, lower)
        return np.float64(min(clipped, upper))
    return np.clip(value, lower, upper)


def _steering_control(self, target_lane_index) -> float:
    """ControlledVehicle.steering_control with clip_scalar for np.clip."""
    target_lane = self.road.network.get_lane(target_lane_index)
    lane_coords = target_lane.local_coordinates(self.position)
    lane_next_coords = lane_coords[0] + self.speed * self.TAU_PURSUIT
    lane_future_heading = target_lane.heading_at(lane_next_coords)
    lateral_speed_command = -self.KP_LATERAL * lane_coords[1]
    heading_command = np.arcsin(clip_scalar(lateral_speed_command / utils.not_zero(self.speed), -1, 1))
    heading_ref = lane_future_heading + clip_scalar(heading_command, -np.pi / 4, np.pi / 4)
    heading_rate_command = self.KP_HEADING * utils.wrap_to_pi(heading_ref - self.heading)
    slip_angle = np.arcsin(
        clip_scalar(self.LENGTH / 2 / utils.not_zero(self.speed) * heading_rate_command, -1, 1)
    )
    steering_angle = np.arctan(2 * np.tan(slip_angle))
    steering_angle = clip_scalar(steering_angle, -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE)
    return float(steering_angle)


def _idm_act(self, action=None) -> None:
    """IDMVehicle.act with clip_scalar for np.clip."""
    if self.crashed:
        return
    action = {}
    self.follow_road()
    if self.enable_lane_change:
        self.change_lane_policy()
    action["steering"] = self.steering_control(self.target_lane_index)
    action["steering"] = clip_scalar(action["steering"], -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE)
    front_vehicle, rear_vehicle = self.road.neighbour_vehicles(self, self.lane_index)
    action["acceleration"] = self.acceleration(
        ego_vehicle=self, front_vehicle=front_vehicle, rear_vehicle=rear_vehicle
    )
    # While changing lane, respect the leaders of both the current and the target lane.
    if self.lane_index != self.target_lane_index:
        front_vehicle, rear_vehicle = self.road.neighbour_vehicles(self, self.target_lane_index)
        target_idm_acceleration = self.acceleration(
            ego_vehicle=self, front_vehicle=front_vehicle, rear_vehicle=rear_vehicle
        )
        action["acceleration"] = min(action["acceleration"], target_idm_acceleration)
    action["acceleration"] = clip_scalar(action["acceleration"], -self.ACC_MAX, self.ACC_MAX)
    Vehicle.act(self, action)  # as the stock code: skip ControlledVehicle.act, which would re-plan


def _idm_acceleration(self, ego_vehicle, front_vehicle=None, rear_vehicle=None) -> float:
    """IDMVehicle.acceleration with clip_scalar for np.clip."""
    if not ego_vehicle or not isinstance(ego_vehicle, Vehicle):
        return 0
    ego_target_speed = getattr(ego_vehicle, "target_speed", 0)
    if ego_vehicle.lane and ego_vehicle.lane.speed_limit is not None:
        ego_target_speed = clip_scalar(ego_target_speed, 0, ego_vehicle.lane.speed_limit)
    acceleration = self.COMFORT_ACC_MAX * (
        1 - np.power(max(ego_vehicle.speed, 0) / abs(utils.not_zero(ego_target_speed)), self.DELTA)
    )
    if front_vehicle:
        d = ego_vehicle.lane_distance_to(front_vehicle)
        acceleration -= self.COMFORT_ACC_MAX * np.power(
            self.desired_gap(ego_vehicle, front_vehicle) / utils.not_zero(d), 2
        )
    return acceleration


def _direction(self) -> np.ndarray:
    """RoadObject.direction, memoised on the heading object: floats are immutable, so same object, same bits."""
    heading = self.heading
    memo = self.__dict__.get("_direction_memo")
    if memo is not None and memo[0] is heading:
        return memo[1].copy()
    direction = np.array([np.cos(heading), np.sin(heading)])
    if type(heading) in _FLOAT_TYPES:
        self._direction_memo = (heading, direction.copy())  # a copy: callers may mutate what we return
    return direction


def _velocity(self) -> np.ndarray:
    """Vehicle.velocity, memoised on the speed and heading objects (installed only with the stock direction)."""
    speed, heading = self.speed, self.heading
    memo = self.__dict__.get("_velocity_memo")
    if memo is not None and memo[0] is speed and memo[1] is heading:
        return memo[2].copy()
    velocity = speed * self.direction
    if type(speed) in _FLOAT_TYPES and type(heading) in _FLOAT_TYPES:
        self._velocity_memo = (speed, heading, velocity.copy())
    return velocity


def _kinematic_step(self, dt: float) -> None:
    """Vehicle.step; ``position += speed * [cos, sin] * dt`` is evaluated per component, same ops and order."""
    position = self.position
    if not (
        type(position) is np.ndarray
        and position.dtype == np.float64
        and position.shape == (2,)
        and type(self.speed) in _NUMBER_TYPES
        and type(dt) in _NUMBER_TYPES
    ):
        return Vehicle.step(self, dt)
    self.clip_actions()
    delta_f = self.action["steering"]
    beta = np.arctan(1 / 2 * np.tan(delta_f))
    course = self.heading + beta
    speed = self.speed
    position[0] += speed * np.cos(course) * dt
    position[1] += speed * np.sin(course) * dt
    if self.impact is not None:
        self.position += self.impact
        self.crashed = True
        self.impact = None
    self.heading += self.speed * np.sin(beta) / (self.LENGTH / 2) * dt
    self.speed += self.action["acceleration"] * dt
    self.on_state_update()


def _idm_step(self, dt: float) -> None:
    """IDMVehicle.step (advance the lane-change timer, then the kinematics) with the fast kinematic step."""
    self.timer += dt
    _kinematic_step(self, dt)


def _stock_direction(cls: type) -> bool:
    return cls.direction is RoadObject.direction


def _idm_step_reaches_vehicle_step(cls: type) -> bool:
    return inherited_after(cls, IDMVehicle, "step") is Vehicle.step


_VEHICLE_REPLACEMENTS = [
    (ControlledVehicle, "steering_control", _steering_control),
    (IDMVehicle, "act", _idm_act),
    (IDMVehicle, "acceleration", _idm_acceleration),
    (RoadObject, "direction", property(_direction, doc=RoadObject.direction.__doc__)),
    (Vehicle, "velocity", property(_velocity, doc=Vehicle.velocity.__doc__), _stock_direction),
    (Vehicle, "step", _kinematic_step),
    (IDMVehicle, "step", _idm_step, _idm_step_reaches_vehicle_step),
]


def fast_class(vehicle_cls: type[RoadObject]) -> type[RoadObject]:
    """``Fast<Name>``: ``vehicle_cls`` plus the fast helpers it still inherits from the stock classes (cached).

    Works for any vehicle class (Vehicle, ControlledVehicle, MDPVehicle, IDMVehicle, LinearVehicle, user
    subclasses); methods the class overrides are never touched. Idempotent on fast classes.
    """
    return derive_fast_subclass(vehicle_cls, _VEHICLE_REPLACEMENTS, module=__name__)


def fast_vehicle(vehicle: RoadObject) -> RoadObject:
    """Switch one (e.g. newly spawned) vehicle to its fast class in place; returns it for chaining."""
    vehicle.__class__ = fast_class(type(vehicle))
    return vehicle
