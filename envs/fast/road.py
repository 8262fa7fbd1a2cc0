"""``FastRoad``: a drop-in ``highway_env`` Road with O(N) neighbour search and a swept collision prefilter.

Identity with the stock ``Road`` rests on three rules:

* every number handed to vehicles is computed by the stock expression, or by one proven bit-identical
  (see ``fast_network``: the axis-aligned lane formula, evaluated in Python floats per item); approximate
  arithmetic is used only in *conservative* filters whose borderline cases are re-decided by the stock code
  (the collision prefilter: a sweep along x, a bounding-circle test and a separating-axis test, with slack);
* loops that have side effects (collisions) run the stock method, for the same pairs, in the same order;
* cached per-lane coordinates are a snapshot of positions, rebuilt after ``step``, at every ``act``, when the
  list of vehicles/objects changes, and—outside ``act``—whenever any position differs from the snapshot.
"""

from __future__ import annotations

import math

import numpy as np
from highway_env.road.lane import AbstractLane
from highway_env.road.road import LaneIndex, Road
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import Landmark, RoadObject

from focalad_rl.envs.fast.network import AxisAlignedStraightLane, accelerate_network
from focalad_rl.envs.fast.subclass import derive_fast_subclass, is_fast_subclass

_NEIGHBOUR_MARGIN = 1  # margin of the stock on_lane test in Road.neighbour_vehicles [m]
_PREFILTER_TOLERANCE = 1e-6  # relative slack of the collision prefilter; float error is ~1e-15 [-]
_SAT_MARGIN = 1e-6  # gap the separating-axis prefilter demands before skipping a pair [m]


class _SceneSnapshot:
    """Positions of the road's vehicles+objects at one instant, with per-lane coordinates computed on demand.

    ``items``: vehicles then objects, as in ``Road.neighbour_vehicles``; ``xy``: their positions as float pairs.
    """

    def __init__(self, items: list[RoadObject]) -> None:
        self.items = items
        self.xy = _gather_xy(items)
        self.is_landmark = [isinstance(item, Landmark) for item in items]
        self.lane_coordinates: dict[AbstractLane, tuple[list[float], list[bool]]] = {}
        self.lane_entries: dict[AbstractLane, list[tuple[float, RoadObject]]] = {}
        self.neighbour_entries: dict[tuple, list[tuple[float, RoadObject]]] = {}

    def coordinates_on(self, lane: AbstractLane) -> tuple[list[float], list[bool]]:
        """Longitudinal coordinate of every item on ``lane`` and whether it passes ``on_lane(margin=1)``."""
        cached = self.lane_coordinates.get(lane)
        if cached is None:
            cached = self.lane_coordinates[lane] = self._compute_coordinates(lane)
        return cached

    def _compute_coordinates(self, lane: AbstractLane) -> tuple[list[float], list[bool]]:
        if type(lane) is AxisAlignedStraightLane and self.items:
            # The exact float formula of AxisAlignedStraightLane, then StraightLane.on_lane's comparisons.
            x_long, long_start, lat_start, long_sign, lat_sign = lane._frame
            half_width = lane.width / 2 + _NEIGHBOUR_MARGIN
            low, high = -lane.VEHICLE_LENGTH, lane.length + lane.VEHICLE_LENGTH
            if x_long:
                pairs = [((x - long_start) * long_sign + 0.0, (y - lat_start) * lat_sign + 0.0) for x, y in self.xy]
            else:
                pairs = [((y - long_start) * long_sign + 0.0, (x - lat_start) * lat_sign + 0.0) for x, y in self.xy]
            longitudinals = [s for s, _ in pairs]
            on_flags = [
                not landmark and abs(r) <= half_width and low <= s < high
                for (s, r), landmark in zip(pairs, self.is_landmark)
            ]
            return longitudinals, on_flags
        longitudinals, on_flags = [], []
        for item, landmark in zip(self.items, self.is_landmark):
            if landmark:  # never looked at by the stock search
                longitudinals.append(0.0)
                on_flags.append(False)
                continue
            s, r = lane.local_coordinates(item.position)
            longitudinals.append(s)
            on_flags.append(bool(lane.on_lane(item.position, s, r, margin=_NEIGHBOUR_MARGIN)))
        return longitudinals, on_flags

    def entries_on(self, lane: AbstractLane) -> list[tuple[float, RoadObject]]:
        """(coordinate, item) for every item on ``lane``, in order (the search without connected lanes)."""
        entries = self.lane_entries.get(lane)
        if entries is None:
            longitudinals, on_flags = self.coordinates_on(lane)
            entries = [(s + 0, item) for s, on, item in zip(longitudinals, on_flags, self.items) if on]
            self.lane_entries[lane] = entries
        return entries

    def entries_for(self, searched_lanes: list[tuple[AbstractLane, float]]) -> list[tuple[float, RoadObject]]:
        """(coordinate in the first lane's frame, item) for every item on one of ``searched_lanes``, in order.

        Like the stock loop, an item is placed on the first searched lane that contains it.
        """
        if len(searched_lanes) == 1 and searched_lanes[0][1] == 0:
            return self.entries_on(searched_lanes[0][0])
        key = tuple((id(lane), offset) for lane, offset in searched_lanes)
        entries = self.neighbour_entries.get(key)
        if entries is None:
            per_lane = [(self.coordinates_on(lane), offset) for lane, offset in searched_lanes]
            entries = []
            for i, item in enumerate(self.items):
                for (longitudinals, on_flags), offset in per_lane:
                    if on_flags[i]:
                        entries.append((longitudinals[i] + offset, item))
                        break
            self.neighbour_entries[key] = entries
        return entries


def _position_xy(position) -> list[float]:
    """[x, y] floats of a position (float64 arrays directly; anything else through a float64 array)."""
    if type(position) is not np.ndarray or position.shape != (2,):
        position = np.asarray(position, dtype=np.float64).reshape(2)
    return position.tolist()


def _gather_xy(items: list[RoadObject]) -> list[list[float]]:
    """The items' positions as [x, y] float pairs (a snapshot: later in-place moves do not change it)."""
    return [_position_xy(item.position) for item in items]


class FastRoad(Road):
    """Drop-in ``highway_env.road.road.Road`` (same constructor) with bit-identical, faster simulation.

    ``trust_positions_during_act``: vehicles' ``act`` never moves anything in highway-env, so during
    :meth:`act` the per-lane cache is reused without re-reading positions. Set it to False on the class or
    instance if your vehicles teleport inside ``act``.
    """

    trust_positions_during_act = True

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if self.network is not None:
            accelerate_network(self.network)

    # --- per-substep scene cache -------------------------------------------------------------------------
    def invalidate_scene_cache(self) -> None:
        """Drop cached positions and lane coordinates (done automatically at act/step)."""
        self.__dict__.pop("_scene_snapshot", None)

    def _scene(self) -> _SceneSnapshot:
        items = self.vehicles + self.objects
        snapshot = self.__dict__.get("_scene_snapshot")
        if snapshot is not None and snapshot.items == items:
            trusted = self.__dict__.get("_acting", False) and self.trust_positions_during_act
            if trusted or snapshot.xy == _gather_xy(items):
                return snapshot
        snapshot = self._scene_snapshot = _SceneSnapshot(items)
        return snapshot

    def _searched_lanes(self, lane_index: LaneIndex, lane: AbstractLane) -> list[tuple[AbstractLane, float]]:
        """The lanes the stock ``neighbour_vehicles`` scans, each with its offset into ``lane``'s frame."""
        searched: list[tuple[AbstractLane, float]] = [(lane, 0)]
        if not self.neighbour_vehicles_connected_lanes:
            return searched
        _from, _to, _id = lane_index
        graph = self.network.graph
        for next_lanes in graph.get(_to, {}).values():
            if _id < len(next_lanes):
                searched.append((next_lanes[_id], lane.length))
            elif next_lanes:
                searched.append((next_lanes[0], lane.length))
        for to_dict in graph.values():
            if to_dict.get(_from):
                previous_lanes = to_dict[_from]
                previous = previous_lanes[_id] if _id < len(previous_lanes) else previous_lanes[0]
                searched.append((previous, -previous.length))
        return searched

    # --- stock API ---------------------------------------------------------------------------------------
    def act(self) -> None:
        """Same as ``Road.act``; positions are frozen meanwhile, so one lane cache serves all vehicles."""
        self.invalidate_scene_cache()
        self._acting = True
        try:
            for vehicle in self.vehicles:
                vehicle.act()
        finally:
            self._acting = False
            self.invalidate_scene_cache()

    def step(self, dt: float) -> None:
        """Same as ``Road.step``; only pairs that pass a conservative bounding-circle test run the stock check."""
        self.invalidate_scene_cache()
        for vehicle in self.vehicles:
            vehicle.step(dt)
        self.invalidate_scene_cache()
        for first, second in self._collision_candidates(dt):
            first.handle_collisions(second, dt)

    def _collision_candidates(self, dt: float) -> list[tuple[RoadObject, RoadObject]]:
        """Stock-ordered (vehicle i, vehicle j>i | object) pairs that ``handle_collisions`` may act on.

        Skipped pairs are ones where the stock method provably returns without side effects: neither checks
        collisions, one is not collidable, or the exact sphere pre-check of ``_is_colliding`` fails by more
        than the float slack. Vehicles overriding ``handle_collisions``/``_is_colliding`` keep all their pairs.
        """
        vehicles, bodies = self.vehicles, self.vehicles + self.objects
        n, k = len(vehicles), len(bodies)
        if n == 0 or k < 2:
            return []
        xy = _gather_xy(bodies)
        half_diagonals = [float(b.diagonal) / 2 for b in bodies]
        checks = [bool(b.check_collisions) for b in bodies]
        collidable = [bool(b.collidable) for b in bodies]
        custom = [_has_custom_collisions(type(v)) for v in vehicles]
        widest = max(half_diagonals)
        tolerance = _PREFILTER_TOLERANCE
        # Per row: no pair is closer than its |dx|, so one bound per vehicle skips most pairs cheaply.
        bounds = []
        for i in range(n):
            bound = half_diagonals[i] + widest + float(vehicles[i].speed) * dt
            bounds.append(bound + tolerance * (1.0 + abs(bound)))
        xs = [x for x, _ in xy]
        widest_bound = max(bounds)
        if math.isfinite(sum(xs) + sum(bounds)):  # inf/NaN anywhere stay in the sums
            # A sweep along x: only neighbours in x can pass a row's bound (plus a margin for rounding).
            order = sorted(range(k), key=xs.__getitem__)
            reach = widest_bound + 1e-3 * abs(widest_bound) + 1e-9
            near = []
            for p, a in enumerate(order):
                x_a = xs[a]
                for b in order[p + 1 :]:
                    if xs[b] - x_a > reach:
                        break
                    i, j = (a, b) if a < b else (b, a)
                    if i < n:  # objects never check against each other
                        near.append((i, j))
            near.sort()  # the stock order: i, then j ascending
        else:
            near = [(i, j) for i in range(n) for j in range(i + 1, k)]
        pairs = []
        for i, j in near:
            if custom[i]:
                continue
            if not ((checks[i] or checks[j]) and collidable[i] and collidable[j]):
                continue  # handle_collisions returns at once
            x_i, y_i = xy[i]
            x_j, y_j = xy[j]
            dx, dy = x_j - x_i, y_j - y_i
            if abs(dx) > bounds[i]:
                continue
            # The sphere pre-check of _is_colliding, with slack for its float rounding. NaN stays in.
            radius = half_diagonals[i] + half_diagonals[j] + float(vehicles[i].speed) * dt
            if math.sqrt(dx * dx + dy * dy) > radius + tolerance * (1.0 + abs(radius)):
                continue
            first, second = vehicles[i], bodies[j]
            if not _clearly_apart(first, second, dt):
                pairs.append((i, j))
        for i in range(n):  # vehicles with their own collision code keep every pair
            if custom[i]:
                pairs.extend((i, j) for j in range(i + 1, k))
        pairs.sort()
        return [(vehicles[i], bodies[j]) for i, j in pairs]

    def neighbour_vehicles(self, vehicle, lane_index: LaneIndex = None):
        """Same preceding/following vehicles as ``Road.neighbour_vehicles``, from the cached lane coordinates."""
        lane_index = lane_index or vehicle.lane_index
        if not lane_index:
            return None, None
        lane = self.network.get_lane(lane_index)
        s = lane.local_coordinates(vehicle.position)[0]
        return self._neighbours_at(vehicle, lane_index, lane, s)

    def _neighbours_at(self, vehicle, lane_index: LaneIndex, lane: AbstractLane, s: float):
        """``neighbour_vehicles(vehicle, lane_index)`` given ``lane = get_lane(lane_index)`` and the vehicle's
        longitudinal coordinate ``s`` on it (callers that already know them skip recomputing)."""
        if self.neighbour_vehicles_connected_lanes:
            entries = self._scene().entries_for(self._searched_lanes(lane_index, lane))
        else:
            entries = self._scene().entries_on(lane)
        s_front = s_rear = v_front = v_rear = None
        # The stock tie-breaking: the last of equal fronts wins, the first of equal rears wins.
        for s_v, v in entries:
            if v is vehicle:
                continue
            if s <= s_v and (s_front is None or s_v <= s_front):
                s_front, v_front = s_v, v
            if s_v < s and (s_rear is None or s_v > s_rear):
                s_rear, v_rear = s_v, v
        return v_front, v_rear

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state.pop("_scene_snapshot", None)
        state.pop("_acting", None)
        return state


def _has_custom_collisions(vehicle_cls: type) -> bool:
    return (
        vehicle_cls.handle_collisions is not RoadObject.handle_collisions
        or vehicle_cls._is_colliding is not RoadObject._is_colliding
        or vehicle_cls.polygon is not RoadObject.polygon
    )


#: ids of the ``velocity``/``direction`` properties that compute ``speed * [cos(heading), sin(heading)]``
#: (ids, so that any class attribute can be looked up; the fast layer adds its own properties).
STOCK_VELOCITIES = {id(RoadObject.velocity), id(Vehicle.velocity)}
STOCK_DIRECTIONS = {id(RoadObject.direction)}


def _velocity_estimate(body: RoadObject) -> tuple[float, float]:
    """``body.velocity`` to within a few ulps (math instead of NumPy: the separating-axis filter has slack)."""
    cls = type(body)
    if id(cls.velocity) in STOCK_VELOCITIES and id(cls.direction) in STOCK_DIRECTIONS:
        speed, heading = float(body.speed), float(body.heading)
        return speed * math.cos(heading), speed * math.sin(heading)
    velocity = body.velocity
    return float(velocity[0]), float(velocity[1])


def _clearly_apart(first: RoadObject, second: RoadObject, dt: float) -> bool:
    """Whether the stock separating-axis test surely finds a gap, even with ``first``'s relative sweep.

    Mirrors ``utils.are_polygons_intersecting`` on the same four rectangle axes with a 1e-6 m margin: when it
    holds, the stock test returns (False, False, None) and ``handle_collisions`` changes nothing.
    """
    if type(second).polygon is not RoadObject.polygon:
        return False
    (first_vx, first_vy), (second_vx, second_vy) = _velocity_estimate(first), _velocity_estimate(second)
    sweep_x, sweep_y = first_vx * dt - second_vx * dt, first_vy * dt - second_vy * dt
    centre_x = float(second.position[0]) - float(first.position[0])
    centre_y = float(second.position[1]) - float(first.position[1])
    bodies = []
    for body in (first, second):
        c, s = math.cos(body.heading), math.sin(body.heading)
        bodies.append((c, s, body.LENGTH / 2, body.WIDTH / 2))
    for c, s, _, _ in bodies:
        for axis_x, axis_y in ((c, s), (-s, c)):
            half_extents = [
                half_length * abs(axis_x * bc + axis_y * bs) + half_width * abs(axis_y * bc - axis_x * bs)
                for bc, bs, half_length, half_width in bodies
            ]
            offset = axis_x * centre_x + axis_y * centre_y  # second's centre, first's at 0
            low_a, high_a = -half_extents[0], half_extents[0]
            swept = axis_x * sweep_x + axis_y * sweep_y
            low_a, high_a = (low_a + swept, high_a) if swept < 0 else (low_a, high_a + swept)
            low_b, high_b = offset - half_extents[1], offset + half_extents[1]
            gap = low_b - high_a if low_a < low_b else low_a - high_b
            if gap > _SAT_MARGIN:
                return True
    return False


_ROAD_REPLACEMENTS = [
    (Road, name, FastRoad.__dict__[name]) for name in ("act", "step", "neighbour_vehicles")
] + [(object, "__getstate__", FastRoad.__getstate__)]
_ROAD_HELPERS = {
    name: FastRoad.__dict__[name]
    for name in ("invalidate_scene_cache", "_scene", "_searched_lanes", "_collision_candidates", "_neighbours_at")
} | {"trust_positions_during_act": True}


def fast_road_class(road_cls: type[Road]) -> type[Road]:
    """FastRoad for ``Road``; for a Road subclass, a derived class replacing only what it did not override."""
    if road_cls is Road:
        return FastRoad
    if issubclass(road_cls, FastRoad) or is_fast_subclass(road_cls):
        return road_cls
    return derive_fast_subclass(road_cls, _ROAD_REPLACEMENTS, _ROAD_HELPERS, module=__name__)
