"""``fast_class``: vehicle subclasses whose pure helpers skip NumPy overhead, with bit-identical results.

Scalar ``np.clip`` and tiny temporary arrays cost microseconds each. The replacements restate the stock code
operation for operation, differing only where the result provably cannot change:

* :func:`clip_scalar` for ``np.clip`` (same value, NaN, signed zero and type); where the clipped value only
  feeds further arithmetic, the same ``min``/``max`` without the ``np.float64`` wrapper;
* ``direction``/``velocity`` memoised on the identity of the (immutable) heading/speed objects;
* ``steering_control``, ``IDMVehicle.acceleration`` (with ``desired_gap`` and ``lane_distance_to`` inlined
  when they are stock) and ``Vehicle.step`` (with ``clip_actions``/``on_state_update`` inlined when stock) in
  Python floats: the same float64 operations in the same order, the lane coordinates of axis-aligned straight
  lanes from the exact float formula of ``fast_network``;
* a fused ``IDMVehicle.act`` for classes whose IDM/MOBIL helpers are all stock: each lane coordinate of the
  vehicle is computed once and reused by ``follow_road``, ``steering_control``, the neighbour search and IDM.

What stays NumPy, called on the very same values as the stock code: every transcendental ufunc
(``arcsin``/``arctan``/``tan``/``cos``/``sin``/``power``: SIMD builds may round differently from ``math``) and
``np.dot`` (BLAS may fuse multiply-adds). Only ``+ - * /``, ``%`` (Python's float modulo is NumPy's floor-mod),
``abs``, comparisons and ``sqrt`` (correctly rounded everywhere) run as Python floats. A replacement is
installed only where the class still inherits the stock method, and everything else is called through
``self``, so user overrides (``desired_gap``, ``change_lane_policy``, ``on_state_update``...) apply.
"""

# ruff: noqa: FURB136, PLR0124  (conditionals beat the min/max builtins on hot paths; x != x is a NaN test)
from __future__ import annotations

import math

import numpy as np
from highway_env import utils
from highway_env.road.lane import AbstractLane
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import RoadObject

from focalad_rl.envs.fast import road as fast_road
from focalad_rl.envs.fast.network import AxisAlignedStraightLane
from focalad_rl.envs.fast.road import FastRoad
from focalad_rl.envs.fast.subclass import derive_fast_subclass, inherited_after
from focalad_rl.envs.numeric import clip_value

_FLOAT_TYPES = (float, np.float64)
_BOUND_TYPES = (int, float, np.float64)
_NUMBER_TYPES = (int, float, np.float64)
_LIMIT_TYPES = (int, float, np.float64, type(None))
_FLOAT64 = np.dtype(np.float64)
_F64 = np.float64
_arcsin, _arctan, _tan, _cos, _sin, _power, _dot, _clip = (
    np.arcsin, np.arctan, np.tan, np.cos, np.sin, np.power, np.dot, np.clip
)
_PI = np.pi
_TWO_PI = 2 * np.pi  # as utils.wrap_to_pi
_QUARTER_PI = np.pi / 4
_NOT_ZERO = 1e-2  # utils.not_zero's default eps
_AXIS_LANE = AxisAlignedStraightLane
_AFTER_END = AbstractLane.after_end
_STOCK_LANE_DISTANCE = RoadObject.lane_distance_to
_STOCK_DESIRED_GAP = IDMVehicle.desired_gap
_STOCK_CLIP_ACTIONS = Vehicle.clip_actions
_STOCK_ON_STATE_UPDATE = Vehicle.on_state_update
_FAST_NEIGHBOURS = FastRoad.neighbour_vehicles


def clip_scalar(value, lower, upper):
    """``np.clip(value, lower, upper)`` for a float value: same value, NaN and signed zero, as ``np.float64``.

    Anything else (ints, arrays, float32 or NaN bounds: their results differ) goes to ``np.clip`` itself.
    """
    if (
        type(value) in _FLOAT_TYPES
        and type(lower) in _BOUND_TYPES
        and type(upper) in _BOUND_TYPES
        and lower == lower
        and upper == upper
    ):
        # NumPy keeps `value` on ties (so -0.0 survives a 0 bound) and propagates NaN; so do max/min with it first.
        # max(value, lower) then min(., upper), spelled out: the builtins cost a microsecond each
        clipped = lower if lower > value else value
        return _F64(upper if upper < clipped else clipped)
    return _clip(value, lower, upper)


def _local(lane, position) -> tuple[float, float]:
    """``lane.local_coordinates(position)`` as a pair (the exact float formula on axis-aligned lanes)."""
    if type(lane) is _AXIS_LANE and type(position) is np.ndarray:
        return lane.coordinates_xy(*position.tolist())
    coordinates = lane.local_coordinates(position)
    return coordinates[0], coordinates[1]


# --- exact shortcuts at zero ---------------------------------------------------------------------------------
def _ufuncs_exact_at_zero() -> bool:
    """Whether this NumPy build maps ±0 to the same ±0 under arcsin/tan/arctan/sin and ±0 to 1 under cos.

    IEEE 754 recommends it and libm/SVML do it; it is checked here, on the running build, for the scalar calls
    the stock code makes. Where it holds, a call on an exact zero is replaced by the value that call returns:
    vehicles driving straight down a lane centre (most of them, most of the time) meet nothing but zeros.
    """
    with np.errstate(all="ignore"):
        for x in (0.0, -0.0, np.float64(0.0), np.float64(-0.0)):
            sign = math.copysign(1.0, x)
            for ufunc in (np.arcsin, np.tan, np.arctan, np.sin):
                y = ufunc(x)
                if not (type(y) is np.float64 and y == 0 and math.copysign(1.0, y) == sign):
                    return False
            if not (np.cos(x) == 1.0 and type(np.cos(x)) is np.float64):
                return False
    return True


_ZERO_EXACT = _ufuncs_exact_at_zero()


def _cos_sin(heading) -> tuple[float, float]:
    """``(float(np.cos(heading)), float(np.sin(heading)))`` for an int/float/float64 heading."""
    if heading == 0 and _ZERO_EXACT:
        return 1.0, float(heading)  # sin keeps the zero's sign
    return float(_cos(heading)), float(_sin(heading))


# --- direction and velocity -----------------------------------------------------------------------------------
def _motion(vehicle):
    """(vx, vy, cos h, sin h) floats of the stock ``velocity``/``direction`` (memoised on the identity of the
    immutable speed and heading objects), or None for speeds/headings of other types."""
    speed, heading = vehicle.speed, vehicle.heading
    memo = vehicle.__dict__.get("_motion_memo")
    if memo is not None and memo[0] is speed and memo[1] is heading:
        return memo[2]
    if type(speed) not in _NUMBER_TYPES or type(heading) not in _NUMBER_TYPES:
        return None
    c, s = _cos_sin(heading)
    parts = (speed * c, speed * s, c, s)  # speed * [cos, sin], element by element
    vehicle._motion_memo = (speed, heading, parts)
    return parts


def _direction_shared(obj) -> np.ndarray:
    """RoadObject.direction, memoised on the heading object; the memo itself: callers must not mutate it."""
    heading = obj.heading
    memo = obj.__dict__.get("_direction_memo")
    if memo is not None and memo[0] is heading:
        return memo[1]
    if type(heading) not in _NUMBER_TYPES:
        return np.array([_cos(heading), _sin(heading)])
    direction = np.array(_cos_sin(heading))  # floats are immutable, so same object, same bits
    obj._direction_memo = (heading, direction)
    return direction


def _velocity_shared(vehicle) -> np.ndarray:
    """Vehicle.velocity (with the stock direction), memoised on the speed and heading objects; do not mutate."""
    speed, heading = vehicle.speed, vehicle.heading
    memo = vehicle.__dict__.get("_velocity_memo")
    if memo is not None and memo[0] is speed and memo[1] is heading:
        return memo[2]
    parts = _motion(vehicle)
    if parts is None:
        return speed * _direction_shared(vehicle)
    velocity = np.array(parts[:2])
    vehicle._velocity_memo = (speed, heading, velocity)
    return velocity


def _direction(self) -> np.ndarray:
    """RoadObject.direction (a fresh array, as the stock property returns)."""
    return _direction_shared(self).copy()


def _velocity(self) -> np.ndarray:
    """Vehicle.velocity (a fresh array); installed only where ``direction`` is the stock one."""
    return _velocity_shared(self).copy()


_DIRECTION_PROPERTY = property(_direction, doc=RoadObject.direction.__doc__)
_VELOCITY_PROPERTY = property(_velocity, doc=Vehicle.velocity.__doc__)
fast_road.STOCK_VELOCITIES.add(id(_VELOCITY_PROPERTY))
fast_road.STOCK_DIRECTIONS.add(id(_DIRECTION_PROPERTY))


def _direction_of(obj) -> np.ndarray:
    """``obj.direction`` for read-only use (no copy when it is the memoised fast property)."""
    if type(obj).direction is _DIRECTION_PROPERTY:
        return _direction_shared(obj)
    return obj.direction


def _velocity_of(obj) -> np.ndarray:
    """``obj.velocity`` for read-only use (no copy when it is the memoised fast property)."""
    if type(obj).velocity is _VELOCITY_PROPERTY:
        return _velocity_shared(obj)
    return obj.velocity


def velocity_xy(obj) -> tuple[float, float]:
    """``obj.velocity`` as two floats (the same values; no array when it is the memoised fast property)."""
    if type(obj).velocity is _VELOCITY_PROPERTY:
        parts = _motion(obj)
        if parts is not None:
            return parts[0], parts[1]
    velocity = obj.velocity
    return float(velocity[0]), float(velocity[1])


def _projected_difference(ego, front):
    """``float(np.dot(ego.velocity - front.velocity, ego.direction))`` for two fast vehicles, else None.

    Along an exact ``direction == [1, ±0]`` the dot product is ``dx * 1 + dy * ±0``, which NumPy and BLAS
    (multiply-add fused or not, accumulated from +0.0) return as exactly ``dx + 0.0`` when ``dy`` is finite.
    """
    if type(ego).velocity is not _VELOCITY_PROPERTY or type(front).velocity is not _VELOCITY_PROPERTY:
        return None
    mine, theirs = _motion(ego), _motion(front)
    if mine is None or theirs is None:
        return None
    dx, dy = mine[0] - theirs[0], mine[1] - theirs[1]
    if mine[2] == 1.0 and mine[3] == 0 and dy - dy == 0:
        return dx + 0.0
    return float(_dot(np.array((dx, dy)), _direction_shared(ego)))


# --- lateral control ------------------------------------------------------------------------------------------
def _steer(self, target_lane, s, r) -> float:
    """ControlledVehicle.steering_control given ``(s, r) = target_lane.local_coordinates(self.position)``.

    Intermediate values are Python floats (NumPy scalars are converted as they come out of the ufuncs: same
    bits); operands of other types (float32...) take the stock expression, whose promotions they may change.
    """
    speed, heading = self.speed, self.heading
    if type(target_lane) is _AXIS_LANE:
        lane_future_heading = target_lane._heading  # float(StraightLane.heading_at(...))
    else:
        lane_future_heading = target_lane.heading_at(s + speed * self.TAU_PURSUIT)
    if not (
        type(speed) in _NUMBER_TYPES
        and type(heading) in _NUMBER_TYPES
        and type(r) in _NUMBER_TYPES
        and type(lane_future_heading) in _NUMBER_TYPES
        and type(self.KP_LATERAL) in _NUMBER_TYPES
        and type(self.KP_HEADING) in _NUMBER_TYPES
        and type(self.LENGTH) in _NUMBER_TYPES
    ):
        return _steer_stock(self, target_lane.heading_at(s + speed * self.TAU_PURSUIT), r)
    # utils.not_zero
    speed_nz = speed if abs(speed) > _NOT_ZERO else (_NOT_ZERO if speed >= 0 else -_NOT_ZERO)
    lateral_speed_command = -self.KP_LATERAL * r
    # np.clip(x, lo, hi) below as min(max(x, lo), hi), spelled out (keeps x on ties, NaN propagates)
    x = lateral_speed_command / speed_nz
    x = -1 if -1 > x else x
    x = 1 if 1 < x else x
    heading_command = x if x == 0 and _ZERO_EXACT else float(_arcsin(x))
    x = -_QUARTER_PI if -_QUARTER_PI > heading_command else heading_command
    heading_ref = lane_future_heading + (_QUARTER_PI if _QUARTER_PI < x else x)
    # utils.wrap_to_pi: Python's float % is NumPy's floor-mod, bit for bit
    heading_rate_command = self.KP_HEADING * (((heading_ref - float(heading) + _PI) % _TWO_PI) - _PI)
    x = self.LENGTH / 2 / speed_nz * heading_rate_command
    x = -1 if -1 > x else x
    x = 1 if 1 < x else x
    if x == 0 and _ZERO_EXACT:
        steering_angle = float(x)  # arctan(2 * tan(arcsin(±0))) = ±0
    else:
        steering_angle = float(_arctan(2 * float(_tan(_arcsin(x)))))
    return float(clip_value(steering_angle, -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE))


def _steer_stock(self, lane_future_heading, r) -> float:
    """The stock expression of ControlledVehicle.steering_control, from the future heading and lateral offset."""
    lateral_speed_command = -self.KP_LATERAL * r
    heading_command = np.arcsin(np.clip(lateral_speed_command / utils.not_zero(self.speed), -1, 1))
    heading_ref = lane_future_heading + np.clip(heading_command, -np.pi / 4, np.pi / 4)
    heading_rate_command = self.KP_HEADING * utils.wrap_to_pi(heading_ref - self.heading)
    slip_angle = np.arcsin(np.clip(self.LENGTH / 2 / utils.not_zero(self.speed) * heading_rate_command, -1, 1))
    steering_angle = np.arctan(2 * np.tan(slip_angle))
    return float(np.clip(steering_angle, -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE))


def _steering_control(self, target_lane_index) -> float:
    """ControlledVehicle.steering_control."""
    target_lane = self.road.network.get_lane(target_lane_index)
    s, r = _local(target_lane, self.position)
    return _steer(self, target_lane, s, r)


# --- longitudinal control -------------------------------------------------------------------------------------
def _free_term(self, ego_vehicle):
    """``np.power(max(v, 0) / |not_zero(v0)|, DELTA)`` of IDMVehicle.acceleration (v0 clipped to the limit).

    With int/float/float64 operands the base's type (float or float64) cannot change the float64 power; other
    types (float32...) take the stock expression, whose NumPy promotions they may change.
    """
    target_speed = getattr(ego_vehicle, "target_speed", 0)
    speed, delta = ego_vehicle.speed, self.DELTA
    lane = ego_vehicle.lane
    limit = lane.speed_limit if lane else None
    if not (
        type(target_speed) in _NUMBER_TYPES
        and type(speed) in _NUMBER_TYPES
        and type(delta) in _NUMBER_TYPES
        and type(limit) in _LIMIT_TYPES
    ):
        if limit is not None:
            target_speed = _clip(target_speed, 0, limit)
        return _power(max(speed, 0) / abs(utils.not_zero(target_speed)), delta)
    if limit is not None:
        if limit == limit:  # np.clip(target_speed, 0, limit)
            target_speed = 0 if 0 > target_speed else target_speed
            target_speed = limit if limit < target_speed else target_speed
        else:
            target_speed = _clip(target_speed, 0, limit)
    if not abs(target_speed) > _NOT_ZERO:  # utils.not_zero
        target_speed = _NOT_ZERO if target_speed >= 0 else -_NOT_ZERO
    base = (0 if 0 > speed else speed) / abs(target_speed)  # max(speed, 0)
    # A few remembered powers per vehicle (np.power is pure): cruising vehicles ask the same one substep after
    # substep, and MOBIL asks for each neighbour's twice.
    memo = self.__dict__.get("_power_memo")
    if memo is None or memo[0] is not delta or len(memo[1]) > 8:
        memo = self._power_memo = (delta, {})
    power = memo[1].get(base)
    if power is None:
        power = _power(base, delta)
        if base > 0:  # equal positive floats have equal bits (a zero's sign could matter; NaN never matches)
            memo[1][base] = power
    return power


_ROOTS: dict[float, float] = {}


def _sqrt(value: float) -> float:
    """``float(np.sqrt(value))`` (cached per value: IDM's ``sqrt(ab)`` is a per-class constant)."""
    root = _ROOTS.get(value)
    if root is None:
        root = float(np.sqrt(value))
        if value and value == value and len(_ROOTS) < 256:  # no ±0.0 or NaN keys
            _ROOTS[value] = root
    return root


def _interaction_term(self, ego_vehicle, front_vehicle, ego_s=None):
    """``np.power(desired_gap / not_zero(d), 2)`` of IDMVehicle.acceleration.

    ``ego_s``: the ego's longitudinal coordinate on ``ego_vehicle.lane``, if already known.
    """
    if type(ego_vehicle).lane_distance_to is _STOCK_LANE_DISTANCE:
        lane = ego_vehicle.lane
        if ego_s is None:
            ego_s = _local(lane, ego_vehicle.position)[0]
        d = _local(lane, front_vehicle.position)[0] - ego_s
    else:
        d = ego_vehicle.lane_distance_to(front_vehicle)
    if type(self).desired_gap is _STOCK_DESIRED_GAP:
        d0, tau = self.DISTANCE_WANTED, self.TIME_WANTED
        ab = -self.COMFORT_ACC_MAX * self.COMFORT_ACC_MIN
        speed = ego_vehicle.speed
        if (
            type(speed) in _NUMBER_TYPES
            and type(d0) in _NUMBER_TYPES
            and type(tau) in _NUMBER_TYPES
            and type(ab) in _NUMBER_TYPES
        ):
            dv = _projected_difference(ego_vehicle, front_vehicle)
            if dv is None:
                dv = _dot(_velocity_of(ego_vehicle) - _velocity_of(front_vehicle), _direction_of(ego_vehicle))
                dv = float(dv) if type(dv) is _F64 else None
        else:
            dv = None
        if dv is not None:  # all float64 arithmetic, so the float value of dv gives the same bits
            gap = d0 + speed * tau + speed * dv / (2 * _sqrt(ab))
        else:
            dv = _dot(_velocity_of(ego_vehicle) - _velocity_of(front_vehicle), _direction_of(ego_vehicle))
            gap = d0 + speed * tau + speed * dv / (2 * np.sqrt(ab))
    else:
        gap = self.desired_gap(ego_vehicle, front_vehicle)
    if not abs(d) > _NOT_ZERO:
        d = _NOT_ZERO if d >= 0 else -_NOT_ZERO
    elif type(d) not in _NUMBER_TYPES and type(gap) is float:
        gap = _F64(gap)  # the stock gap is a float64, whose promotion with d may differ from a float's
    return _power(gap / d, 2.0)  # np.power(x, 2) resolves to the same float64 loop with 2.0


def _idm_acceleration(self, ego_vehicle, front_vehicle=None, rear_vehicle=None) -> float:
    """IDMVehicle.acceleration."""
    if not ego_vehicle or not isinstance(ego_vehicle, Vehicle):
        return 0
    acceleration = self.COMFORT_ACC_MAX * (1 - _free_term(self, ego_vehicle))
    if front_vehicle:
        acceleration -= self.COMFORT_ACC_MAX * _interaction_term(self, ego_vehicle, front_vehicle)
    return acceleration


# --- IDMVehicle.act -------------------------------------------------------------------------------------------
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


def _idm_act_fused(self, action=None) -> None:
    """IDMVehicle.act for classes with stock IDM/MOBIL helpers, on a fast road: the vehicle's coordinates on
    its current and target lanes are computed once and shared by follow_road, steering, neighbours and IDM."""
    if self.crashed:
        return
    road = self.road
    position = self.position
    if type(road).neighbour_vehicles is not _FAST_NEIGHBOURS or type(position) is not np.ndarray:
        return _idm_act(self)
    searcher = road._neighbours_at
    network = road.network
    # ControlledVehicle.follow_road
    target_index = self.target_lane_index
    target_lane = network.get_lane(target_index)
    target_s, target_r = _local(target_lane, position)
    if type(target_lane) is _AXIS_LANE:
        ended = target_s > target_lane.length - target_lane.VEHICLE_LENGTH / 2  # AbstractLane.after_end
    else:
        ended = target_lane.after_end(position)
    if ended:
        self.target_lane_index = network.next_lane(
            target_index, route=self.route, position=position, np_random=road.np_random
        )
    if self.enable_lane_change:
        self.change_lane_policy()
    if self.target_lane_index is not target_index:
        target_index = self.target_lane_index
        target_lane = network.get_lane(target_index)
        target_s, target_r = _local(target_lane, position)
    steering = _steer(self, target_lane, target_s, target_r)
    steering = _F64(clip_value(steering, -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE))

    lane_index = self.lane_index
    ego_lane = self.lane
    if lane_index == target_index:
        lane, s = target_lane, target_s
    elif lane_index:
        lane = network.get_lane(lane_index)
        s = _local(lane, position)[0]
    if lane_index:
        front_vehicle, _ = searcher(self, lane_index, lane, s)
    else:  # Road.neighbour_vehicles without a lane
        front_vehicle = None
    # IDMVehicle.acceleration(self, front_vehicle); lane_distance_to measures along self.lane
    ego_s = s if lane_index and ego_lane is lane else None
    free = _free_term(self, self)
    acceleration = self.COMFORT_ACC_MAX * (1 - free)
    if front_vehicle:
        acceleration -= self.COMFORT_ACC_MAX * _interaction_term(self, self, front_vehicle, ego_s)
    if lane_index != target_index:
        front_vehicle, _ = searcher(self, target_index, target_lane, target_s)
        target_acceleration = self.COMFORT_ACC_MAX * (1 - free)
        if front_vehicle:
            target_acceleration -= self.COMFORT_ACC_MAX * _interaction_term(self, self, front_vehicle, ego_s)
        acceleration = target_acceleration if target_acceleration < acceleration else acceleration  # min()
    acceleration = _F64(clip_value(acceleration, -self.ACC_MAX, self.ACC_MAX))
    self.action = {"steering": steering, "acceleration": acceleration}  # Vehicle.act


# --- Vehicle.step ---------------------------------------------------------------------------------------------
def _kinematic_step(self, dt: float) -> None:
    """Vehicle.step; ``position += speed * [cos, sin] * dt`` is evaluated per component, same ops and order."""
    position = self.position
    if not (
        type(position) is np.ndarray
        and position.dtype is _FLOAT64
        and position.shape == (2,)
        and type(self.speed) in _NUMBER_TYPES
        and type(self.heading) in _NUMBER_TYPES
        and type(dt) in _NUMBER_TYPES
    ):
        return Vehicle.step(self, dt)
    cls = type(self)
    if cls.clip_actions is _STOCK_CLIP_ACTIONS:
        action = self.action
        speed = self.speed
        if self.crashed:
            action["steering"] = 0
            action["acceleration"] = -1.0 * speed
        action["steering"] = float(action["steering"])
        action["acceleration"] = float(action["acceleration"])
        if speed > self.MAX_SPEED:
            action["acceleration"] = min(action["acceleration"], 1.0 * (self.MAX_SPEED - speed))
        elif speed < self.MIN_SPEED:
            action["acceleration"] = max(action["acceleration"], 1.0 * (self.MIN_SPEED - speed))
    else:
        self.clip_actions()
        action = self.action
        speed = self.speed
    steering = action["steering"]
    straight = _ZERO_EXACT and type(steering) in _FLOAT_TYPES and steering == 0
    # arctan(1/2 * tan(±0)) = ±0, the sign of 1/2 * steering
    beta = 1 / 2 * steering if straight else _arctan(1 / 2 * _tan(steering))
    course = self.heading + beta
    if _ZERO_EXACT and type(course) in _FLOAT_TYPES and course == 0:
        cos_course, sin_course = 1.0, course
    else:
        cos_course, sin_course = _cos(course), _sin(course)
    x, y = position.tolist()
    position[0] = x + speed * cos_course * dt
    position[1] = y + speed * sin_course * dt
    if self.impact is not None:
        self.position += self.impact
        self.crashed = True
        self.impact = None
    heading = self.heading
    # sin(±0) = ±0; the stock sum is a float64 (np.sin's type), which a float64 heading guarantees too
    plain = straight and type(heading) is _F64 and type(self.LENGTH) in _NUMBER_TYPES
    sin_beta = beta if plain else _sin(beta)
    self.heading = heading + speed * sin_beta / (self.LENGTH / 2) * dt
    self.speed = speed + action["acceleration"] * dt
    if cls.on_state_update is _STOCK_ON_STATE_UPDATE:
        road = self.road
        if road:
            network = road.network
            self.lane_index = network.get_closest_lane_index(self.position, self.heading)
            self.lane = network.get_lane(self.lane_index)
            if road.record_history:
                self.history.appendleft(self.create_from(self))
    else:
        self.on_state_update()


def _idm_step(self, dt: float) -> None:
    """IDMVehicle.step (advance the lane-change timer, then the kinematics) with the fast kinematic step."""
    self.timer += dt
    _kinematic_step(self, dt)


# --- installation ---------------------------------------------------------------------------------------------
class _Hooks:
    """Attributes a vehicle class may expose for the fast layer to replace (the stock function as default)."""

    #: ``integrate = Vehicle.step`` on a class whose own ``step`` calls ``self.integrate(dt)``
    integrate = Vehicle.step


def _stock_direction(cls: type) -> bool:
    return cls.direction is RoadObject.direction


def _idm_step_reaches_vehicle_step(cls: type) -> bool:
    return inherited_after(cls, IDMVehicle, "step") is Vehicle.step


def _stock_idm_helpers(cls: type) -> bool:
    """Everything the fused IDMVehicle.act inlines is the stock code (change_lane_policy is still called)."""
    return (
        cls.follow_road is ControlledVehicle.follow_road
        and cls.steering_control is ControlledVehicle.steering_control
        and cls.acceleration is IDMVehicle.acceleration
        and not hasattr(cls, "__bool__")  # IDMVehicle.acceleration starts with `if not ego_vehicle`
        and not hasattr(cls, "__len__")
    )


_VEHICLE_REPLACEMENTS = [
    (ControlledVehicle, "steering_control", _steering_control),
    (IDMVehicle, "act", _idm_act),
    (IDMVehicle, "act", _idm_act_fused, _stock_idm_helpers),  # listed later: wins where eligible
    (IDMVehicle, "acceleration", _idm_acceleration),
    (RoadObject, "direction", _DIRECTION_PROPERTY),
    (Vehicle, "velocity", _VELOCITY_PROPERTY, _stock_direction),
    (Vehicle, "step", _kinematic_step),
    (IDMVehicle, "step", _idm_step, _idm_step_reaches_vehicle_step),
    (_Hooks, "integrate", _kinematic_step),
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
