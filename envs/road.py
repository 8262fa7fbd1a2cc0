"""The road and the moving window of background traffic.

The highway is straight, ``lanes_count`` lanes of 4 m (lane 0 is the leftmost, as in highway-env) and 10 km
long. An optional on-ramp is a separate edge parallel to the rightmost lane that ends at ``ramp_end``; keeping it
off the main edge means MOBIL never sends background traffic (or the expert) onto it.

Background traffic lives only in a window around the ego: vehicles that fall more than a margin outside it are
removed and new ones enter at its edges, so the simulation pays for the ~12 cars anyone can see instead of the
hundreds a static spawn needs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle

LANE_WIDTH = StraightLane.DEFAULT_WIDTH  # 4 m
ROAD_LENGTH = 10_000.0  # m
MAIN_EDGE = ("0", "1")
RAMP_EDGE = ("r0", "r1")
MIN_SPAWN_GAP = 20.0  # m between bumpers of vehicles on the same lane at spawn
DROP_MARGIN = 20.0  # m beyond the window before a vehicle is removed


@dataclass(frozen=True)
class Ramp:
    """An on-ramp lane right of the rightmost main lane, from ``start`` to ``end`` (world x, m)."""

    start: float
    end: float


def build_road(lanes_count: int, speed_limit: float, np_random: np.random.Generator,
               ramp: Ramp | None = None) -> Road:
    """A straight highway (+ optional ramp) as a stock highway-env ``Road``."""
    network = RoadNetwork()
    for lane in range(lanes_count):
        y = lane * LANE_WIDTH
        left = LineType.CONTINUOUS_LINE if lane == 0 else LineType.STRIPED
        right = LineType.CONTINUOUS_LINE if lane == lanes_count - 1 and ramp is None else LineType.NONE
        network.add_lane(*MAIN_EDGE, StraightLane([0.0, y], [ROAD_LENGTH, y], line_types=(left, right),
                                                  speed_limit=speed_limit))
    if ramp is not None:
        y = lanes_count * LANE_WIDTH
        network.add_lane(*RAMP_EDGE, StraightLane([ramp.start, y], [ramp.end, y],
                                                  line_types=(LineType.STRIPED, LineType.CONTINUOUS_LINE),
                                                  forbidden=False, speed_limit=speed_limit))
    return Road(network=network, np_random=np_random, record_history=False)


def main_lane(lane: int) -> tuple[str, str, int]:
    return (*MAIN_EDGE, lane)


def lane_is_free(road: Road, lane_index, x: float, gap: float = MIN_SPAWN_GAP) -> bool:
    """No vehicle on ``lane_index`` has its centre within ``gap`` + a car length of ``x``."""
    for v in road.vehicles:
        if v.lane_index == lane_index and abs(v.position[0] - x) < gap + v.LENGTH:
            return False
    return True


def spawn_vehicle(road: Road, lane_index, x: float, speed: float, vehicle_class=IDMVehicle) -> IDMVehicle:
    """Create (but do not add) a vehicle centred on ``lane_index`` at world ``x`` with a randomised IDM."""
    lane = road.network.get_lane(lane_index)
    s, _ = lane.local_coordinates(np.array([x, 0.0]))
    vehicle = vehicle_class(road, lane.position(s, 0.0), lane.heading_at(s), speed)
    vehicle.target_speed = speed
    if isinstance(vehicle, IDMVehicle):
        vehicle.randomize_behavior()  # background drivers differ (only the IDM exponent, as highway-env)
    return vehicle


def fill_window(road: Road, ego, count: int, lanes_count: int, ahead: float, behind: float,
                rng: np.random.Generator, edge_only: bool = False, on_create=None,
                keep_clear: list | None = None) -> list:
    """Add background vehicles until ``count`` are in the window; returns the new vehicles.

    ``keep_clear`` lists (lane, x_min, x_max) world stretches a scenario needs empty (e.g. between the ego and a
    braking lead). With ``edge_only`` new vehicles enter at the window's far edges (the steady state); otherwise anywhere.
    Vehicles entering ahead drive a little slower than the ego on average, those behind a little faster, so the
    window stays populated where it matters.
    """
    background = [v for v in road.vehicles if getattr(v, "role", "background") == "background"]
    added = []
    attempts = 0
    while len(background) + len(added) < count and attempts < 10 * count:
        attempts += 1
        lane = int(rng.integers(lanes_count))
        if edge_only:
            front = bool(rng.random() < 0.6)
            offset = ahead - rng.random() * 20.0 if front else -behind + rng.random() * 20.0
        else:
            offset = rng.uniform(-behind, ahead)
            front = offset > 0
        x = float(ego.position[0] + offset)
        if abs(offset) < 15.0 or not lane_is_free(road, main_lane(lane), x):
            continue
        if any(lane == c_lane and x_min <= x <= x_max for c_lane, x_min, x_max in keep_clear or ()):
            continue
        base = ego.speed if ego.speed > 5 else 25.0
        speed = float(np.clip(base + (rng.uniform(-6.0, 1.0) if front else rng.uniform(-1.0, 5.0)), 15.0, 32.0))
        vehicle = spawn_vehicle(road, main_lane(lane), x, speed)
        vehicle.role = "background"
        if on_create is not None:
            vehicle = on_create(vehicle)
        road.vehicles.append(vehicle)
        added.append(vehicle)
    return added


def drop_far_vehicles(road: Road, ego, ahead: float, behind: float) -> int:
    """Remove background vehicles far outside the window; returns how many were removed."""
    keep = []
    for v in road.vehicles:
        dx = v.position[0] - ego.position[0]
        far = dx > ahead + DROP_MARGIN or dx < -(behind + DROP_MARGIN)
        if far and getattr(v, "role", "background") == "background" and v is not ego:
            continue
        keep.append(v)
    removed = len(road.vehicles) - len(keep)
    road.vehicles[:] = keep
    return removed
