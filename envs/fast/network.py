"""Exact, faster lane geometry and closest-lane search for highway-env road networks.

Most highway-env roads are built from ``StraightLane`` segments along a world axis (direction exactly (±1, 0) or
(0, ±1)). For those, ``np.dot(position - start, direction)`` multiplies by exact 0s and ±1s, so the stock result
equals one subtraction, bit for bit. NumPy's ``dot`` (OpenBLAS ``ddot``) accumulates from +0.0, so it never returns
-0.0; we add ``+ 0.0`` to reproduce that too. Every other lane type keeps its stock code.
"""

# ruff: noqa: FURB136, PLR0124  (conditionals beat the min/max builtins on hot paths; x != x is a NaN test)
from __future__ import annotations

import math

import numpy as np
from highway_env.road.lane import AbstractLane, SineLane, StraightLane
from highway_env.road.road import LaneIndex, RoadNetwork
from highway_env.utils import get_class_path

from focalad_rl.envs.fast.subclass import derive_fast_subclass

_TWO_PI = 2 * math.pi
_FLOAT64 = np.dtype(np.float64)


def _unit_axis(direction: np.ndarray) -> tuple[int, float] | None:
    """(component index, ±1.0) if ``direction`` is an exact world-axis unit vector, else None."""
    x, y = float(direction[0]), float(direction[1])
    if abs(x) == 1.0 and y == 0.0:
        return 0, x
    if abs(y) == 1.0 and x == 0.0:
        return 1, y
    return None


class _AxisAlignedCoordinates:
    """Mixin: bit-identical ``local_coordinates`` of a straight lane whose direction is a world axis."""

    _stock_class: type[StraightLane]
    _start_x: float
    _start_y: float
    _long_axis: int
    _long_sign: float
    _lat_axis: int
    _lat_sign: float

    def _cache_axes(self) -> None:
        """Store the start point and the axis/sign of both lane directions as plain floats."""
        self._start_x, self._start_y = float(self.start[0]), float(self.start[1])
        self._long_axis, self._long_sign = _unit_axis(self.direction)
        self._lat_axis, self._lat_sign = _unit_axis(self.direction_lateral)
        start = (self._start_x, self._start_y)
        # (x is the longitudinal axis, longitudinal start, lateral start, longitudinal sign, lateral sign)
        self._heading = float(self.heading)
        self._frame = (self._long_axis == 0, start[self._long_axis], start[self._lat_axis], self._long_sign,
                       self._lat_sign)

    def coordinates_xy(self, x: float, y: float) -> tuple[float, float]:
        """``local_coordinates`` of the world point (x, y) given as floats (same bits)."""
        x_long, long_start, lat_start, long_sign, lat_sign = self._frame
        if x_long:
            return (x - long_start) * long_sign + 0.0, (y - lat_start) * lat_sign + 0.0
        return (y - long_start) * long_sign + 0.0, (x - lat_start) * lat_sign + 0.0

    def _straight_local_coordinates(self, position: np.ndarray) -> tuple[float, float]:
        offset = (float(position[0]) - self._start_x, float(position[1]) - self._start_y)
        # "+ 0.0": ddot's zero-initialised accumulator turns -0.0 into +0.0; so do we.
        return (
            offset[self._long_axis] * self._long_sign + 0.0,
            offset[self._lat_axis] * self._lat_sign + 0.0,
        )

    def to_config(self) -> dict:
        """Serialise as the stock class, so configs stay loadable without this module."""
        config = super().to_config()
        config["class_path"] = get_class_path(self._stock_class)
        return config


class AxisAlignedStraightLane(_AxisAlignedCoordinates, StraightLane):
    """A ``StraightLane`` along a world axis; same numbers as the stock lane, fewer NumPy calls."""

    _stock_class = StraightLane

    def local_coordinates(self, position: np.ndarray) -> tuple[float, float]:
        return self._straight_local_coordinates(position)


class AxisAlignedSineLane(_AxisAlignedCoordinates, SineLane):
    """A ``SineLane`` whose underlying chord is along a world axis (the merge-v0 ramp)."""

    _stock_class = SineLane

    def local_coordinates(self, position: np.ndarray) -> tuple[float, float]:
        longitudinal, lateral = self._straight_local_coordinates(position)
        # Same expression as SineLane.local_coordinates, so np.sin sees the very same argument.
        return longitudinal, lateral - self.amplitude * np.sin(self.pulsation * longitudinal + self.phase)


_AXIS_ALIGNED_TWIN = {StraightLane: AxisAlignedStraightLane, SineLane: AxisAlignedSineLane}


def accelerate_lane(lane: AbstractLane) -> AbstractLane:
    """Swap an exact ``StraightLane``/``SineLane`` along a world axis to its fast twin, in place; else no-op.

    Lanes are treated as immutable afterwards (the start point and directions are cached as floats).
    """
    twin = _AXIS_ALIGNED_TWIN.get(type(lane))
    if twin is not None and _unit_axis(lane.direction) and _unit_axis(lane.direction_lateral):
        lane.__class__ = twin
        lane._cache_axes()
    elif isinstance(lane, _AxisAlignedCoordinates) and "_frame" not in lane.__dict__:
        lane._cache_axes()  # e.g. unpickled from an older version of this module
    return lane


class FastRoadNetwork(RoadNetwork):
    """A ``RoadNetwork`` whose ``get_closest_lane_index`` is pure-float arithmetic for axis-aligned lanes.

    The lane table is built lazily and rebuilt after ``add_lane``; if you edit ``graph`` directly after the
    first query, call :meth:`invalidate_lane_table`.
    """

    def add_lane(self, _from: str, _to: str, lane: AbstractLane) -> None:
        RoadNetwork.add_lane(self, _from, _to, lane)
        self.invalidate_lane_table()

    def invalidate_lane_table(self) -> None:
        """Forget the cached lane table (call after mutating ``graph`` by hand)."""
        self.__dict__.pop("_lane_table", None)

    def _build_lane_table(self) -> tuple[list[tuple], list[tuple]]:
        """Lanes in the stock search order, plus "longitudinal groups" of axis-aligned straight lanes.

        Lanes of one road share the longitudinal axis, start, length and heading, hence the same
        longitudinal and heading terms of ``distance_with_heading``: those are computed once per group.
        Entries: (index, lane, group or None, lateral axis, lateral start).
        """
        table, groups, group_of = [], [], {}
        for _from, to_dict in self.graph.items():
            for _to, lanes in to_dict.items():
                for _id, lane in enumerate(lanes):
                    accelerate_lane(lane)
                    if type(lane) is not AxisAlignedStraightLane:
                        table.append(((_from, _to, _id), lane, None, 0, 0.0))
                        continue
                    start = (lane._start_x, lane._start_y)
                    key = (
                        lane._long_axis,
                        start[lane._long_axis],
                        lane._long_sign,
                        float(lane.length),
                        float(lane.heading),
                    )
                    if key not in group_of:
                        group_of[key] = len(groups)
                        groups.append(key)
                    # |r| = |(c - start) * (+-1) + 0.0| = |c - start| exactly.
                    table.append(((_from, _to, _id), lane, group_of[key], lane._lat_axis, start[lane._lat_axis]))
        self._lane_table = (table, groups)
        return self._lane_table

    def get_closest_lane_index(self, position: np.ndarray, heading: float | None = None) -> LaneIndex:
        """Same lane as ``RoadNetwork.get_closest_lane_index`` (incl. np.argmin's first-minimum/NaN rules)."""
        table, groups = self.__dict__.get("_lane_table") or self._build_lane_table()
        if not table:
            return RoadNetwork.get_closest_lane_index(self, position, heading)
        if type(position) is np.ndarray and position.dtype is _FLOAT64 and position.shape == (2,):
            coordinates = position.tolist()
        else:
            coordinates = (float(position[0]), float(position[1]))
        heading_value = None if heading is None else float(heading)
        group_terms = []
        for long_axis, long_start, long_sign, length, lane_heading in groups:
            s = (coordinates[long_axis] - long_start) * long_sign + 0.0
            angle = None
            if heading_value is not None:
                # utils.wrap_to_pi; Python's float % matches NumPy's floor-mod bit for bit.
                angle = 1.0 * abs(((heading_value - lane_heading + math.pi) % _TWO_PI) - math.pi)
            # max(s - length, 0) and max(0 - s, 0), spelled out (the builtin costs more than the comparison)
            excess, shortfall = s - length, 0 - s
            group_terms.append((0 if 0 > excess else excess, 0 if 0 > shortfall else shortfall, angle))
        best_index, best_distance = None, None
        for index, lane, group, lat_axis, lat_start in table:
            if group is None:
                distance = lane.distance_with_heading(position, heading)
            else:
                excess, shortfall, angle = group_terms[group]
                # Same association order as AbstractLane.distance_with_heading.
                distance = abs(coordinates[lat_axis] - lat_start) + excess + shortfall
                if angle is not None:
                    distance = distance + angle
            if distance != distance:
                return index  # np.argmin returns the first NaN
            if best_distance is None or distance < best_distance:
                best_index, best_distance = index, distance
        return best_index

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state.pop("_lane_table", None)
        return state


def accelerate_network(network: RoadNetwork) -> RoadNetwork:
    """Make ``network`` use the fast closest-lane search and fast axis-aligned lanes, in place.

    Plain ``RoadNetwork`` objects become :class:`FastRoadNetwork`; subclasses get a derived ``Fast<Name>`` that
    only replaces methods they did not override themselves.
    """
    if not isinstance(network, FastRoadNetwork):
        if type(network) is RoadNetwork:
            network.__class__ = FastRoadNetwork
        else:
            network.__class__ = derive_fast_subclass(
                type(network),
                [
                    (RoadNetwork, "get_closest_lane_index", FastRoadNetwork.get_closest_lane_index),
                    (RoadNetwork, "add_lane", FastRoadNetwork.add_lane),
                    (object, "__getstate__", FastRoadNetwork.__getstate__),
                ],
                helpers={
                    "invalidate_lane_table": FastRoadNetwork.invalidate_lane_table,
                    "_build_lane_table": FastRoadNetwork._build_lane_table,
                },
                module=__name__,
            )
    for lane in network.lanes_list():
        accelerate_lane(lane)
    network.invalidate_lane_table()
    return network
