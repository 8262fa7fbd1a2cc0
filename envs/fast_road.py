"""``FastRoad``: a drop-in ``highway_env`` Road with O(N) neighbour search and a vectorised collision prefilter.

Identity with the stock ``Road`` rests on three rules:

* every number handed to vehicles is computed by the stock expression, or by one proven bit-identical
  (see ``fast_network``); vectorised NumPy is used only for exact element-wise ops and for *conservative*
  filters whose borderline cases are re-decided by the stock code;
* loops that have side effects (collisions) run the stock method, for the same pairs, in the same order;
* cached per-lane coordinates are a snapshot of positions, rebuilt after ``step``, at every ``act``, when the
  list of vehicles/objects changes, and—outside ``act``—whenever any position differs from the snapshot.
"""

from __future__ import annotations

import math

import numpy as np
from highway_env.road.lane import AbstractLane
from highway_env.road.road import LaneIndex, Road
from highway_env.vehicle.objects import Landmark, RoadObject

from focalad_rl.envs.fast_network import AxisAlignedStraightLane, accelerate_network
from focalad_rl.envs.fast_subclass import derive_fast_subclass, is_fast_subclass

_NEIGHBOUR_MARGIN = 1  # margin of the stock on_lane test in Road.neighbour_vehicles [m]
_PREFILTER_TOLERANCE = 1e-6  # relative slack of the collision prefilter; float error is ~1e-15 [-]
_SAT_MARGIN = 1e-6  # gap the separating-axis prefilter demands before skipping a pair [m]


class _SceneSnapshot:
    """Positions of the road's vehicles+objects at one instant, with per-lane coordinates computed on demand.

    ``items``: vehicles then objects, as in ``Road.neighbour_vehicles``; ``positions``: [K, 2] float64 copy.
    """

    def __init__(self, items: list[RoadObject]) -> None:
        self.items = items
        self.positions = _gather_positions(items)
        self.is_landmark = [isinstance(item, Landmark) for item in items]
        self.lane_coordinates: dict[AbstractLane, tuple[list[float], list[bool]]] = {}
        self.neighbour_entries: dict[tuple, list[tuple[float, RoadObject]]] = {}

    def coordinates_on(self, lane: AbstractLane) -> tuple[list[float], list[bool]]:
        """Longitudinal coordinate of every item on ``lane`` and whether it passes ``on_lane(margin=1)``."""
        cached = self.lane_coordinates.get(lane)
        if cached is None:
            cached = self.lane_coordinates[lane] = self._compute_coordinates(lane)
        return cached

    def _compute_coordinates(self, lane: AbstractLane) -> tuple[list[float], list[bool]]:
        if type(lane) is AxisAlignedStraightLane and len(self.items):
            # Element-wise versions of the exact scalar ops of AxisAlignedStraightLane/StraightLane.on_lane.
            start = np.array([lane._start_x, lane._start_y])
            offsets = self.positions - start
            longitudinal = offsets[:, lane._long_axis] * lane._long_sign + 0.0
            lateral = offsets[:, lane._lat_axis] * lane._lat_sign + 0.0
            on_lane = (
                (np.abs(lateral) <= lane.width / 2 + _NEIGHBOUR_MARGIN)
                & (-lane.VEHICLE_LENGTH <= longitudinal)
                & (longitudinal < lane.length + lane.VEHICLE_LENGTH)
            )
            on_flags = [bool(flag) and not landmark for flag, landmark in zip(on_lane, self.is_landmark)]
            return longitudinal.tolist(), on_flags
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

    def entries_for(self, searched_lanes: list[tuple[AbstractLane, float]]) -> list[tuple[float, RoadObject]]:
        """(coordinate in the first lane's frame, item) for every item on one of ``searched_lanes``, in order.

        Like the stock loop, an item is placed on the first searched lane that contains it.
        """
        key = (
            id(searched_lanes[0][0])
            if len(searched_lanes) == 1
            else tuple((id(lane), offset) for lane, offset in searched_lanes)
        )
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


def _gather_positions(items: list[RoadObject]) -> np.ndarray:
    """[K, 2] float64 copy of the items' positions."""
    if not items:
        return np.empty((0, 2))
    return np.array([item.position for item in items], dtype=np.float64)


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
            if trusted or np.array_equal(snapshot.positions, _gather_positions(items)):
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
        n, k = len(vehicles), len(vehicles) + len(self.objects)
        if n == 0 or k < 2:
            return []
        positions = _gather_positions(bodies)
        if positions.shape != (k, 2):
            return [(v, o) for i, v in enumerate(vehicles) for o in vehicles[i + 1 :] + self.objects]
        diagonals = np.array([b.diagonal for b in bodies], dtype=np.float64)
        reach = np.array([v.speed for v in vehicles], dtype=np.float64) * dt
        checks = np.array([bool(b.check_collisions) for b in bodies])
        collidable = np.array([bool(b.collidable) for b in bodies])
        custom = np.array([_has_custom_collisions(type(v)) for v in vehicles])

        delta = positions[None, :, :] - positions[:n, None, :]
        distance = np.sqrt(delta[..., 0] ** 2 + delta[..., 1] ** 2)
        radius = (diagonals[:n, None] + diagonals[None, :]) / 2 + reach[:, None]
        # NaN distances compare False, so they stay candidates and the stock code decides.
        far = distance > radius + _PREFILTER_TOLERANCE * (1.0 + np.abs(radius))
        inert = ~(checks[:n, None] | checks[None, :]) | ~(collidable[:n, None] & collidable[None, :])
        candidate = custom[:, None] | ~(far | inert)
        candidate &= np.arange(k)[None, :] > np.arange(n)[:, None]  # j > i, objects after all vehicles
        rows, columns = np.nonzero(candidate)  # row-major: the stock double-loop order
        return [
            (vehicles[i], bodies[j])
            for i, j in zip(rows.tolist(), columns.tolist())
            if custom[i] or not _clearly_apart(vehicles[i], bodies[j], dt)
        ]

    def neighbour_vehicles(self, vehicle, lane_index: LaneIndex = None):
        """Same preceding/following vehicles as ``Road.neighbour_vehicles``, from the cached lane coordinates."""
        lane_index = lane_index or vehicle.lane_index
        if not lane_index:
            return None, None
        lane = self.network.get_lane(lane_index)
        s = lane.local_coordinates(vehicle.position)[0]
        entries = self._scene().entries_for(self._searched_lanes(lane_index, lane))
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


def _clearly_apart(first: RoadObject, second: RoadObject, dt: float) -> bool:
    """Whether the stock separating-axis test surely finds a gap, even with ``first``'s relative sweep.

    Mirrors ``utils.are_polygons_intersecting`` on the same four rectangle axes with a 1e-6 m margin: when it
    holds, the stock test returns (False, False, None) and ``handle_collisions`` changes nothing.
    """
    if type(second).polygon is not RoadObject.polygon:
        return False
    sweep = first.velocity * dt - second.velocity * dt
    sweep_x, sweep_y = float(sweep[0]), float(sweep[1])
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
    for name in ("invalidate_scene_cache", "_scene", "_searched_lanes", "_collision_candidates")
} | {"trust_positions_during_act": True}


def fast_road_class(road_cls: type[Road]) -> type[Road]:
    """FastRoad for ``Road``; for a Road subclass, a derived class replacing only what it did not override."""
    if road_cls is Road:
        return FastRoad
    if issubclass(road_cls, FastRoad) or is_fast_subclass(road_cls):
        return road_cls
    return derive_fast_subclass(road_cls, _ROAD_REPLACEMENTS, _ROAD_HELPERS, module=__name__)
