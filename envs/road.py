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
from highway_env.vehicle.kinematics import Vehicle

from focalad_rl.constants import LANE_WIDTH, MAX_BRAKING, TRAFFIC_WINDOW

ROAD_LENGTH = 10_000.0  # m
MAIN_EDGE = ("0", "1")
RAMP_EDGE = ("r0", "r1")
MIN_SPAWN_GAP = 20.0  # m between bumpers of vehicles on the same lane at spawn
DROP_MARGIN = 20.0  # m beyond the window before a vehicle is removed
#: what a car entering behind the ego is assumed able to do: brake at SPAWN_BRAKING after SPAWN_REACTION; below
#: highway-env's 6 m/s² IDM limit and with a reaction delay, because IDM ramps its braking up as the gap closes
SPAWN_BRAKING = 5.0  # m/s²
SPAWN_REACTION = 0.5  # s
EGO_BRAKING = MAX_BRAKING  # m/s², the hardest the ego can stop (the tracker's and the expert's limit)


class TrafficVehicle(IDMVehicle):
    """highway-env's IDM vehicle, except that its speed never goes below zero.

    Stock IDM allows speeds down to ``MIN_SPEED`` = −40 m/s: a car stopped too close behind another reverses. The
    step is the stock one (``integrate``, which the fast layer swaps for its bit-identical version) followed by the
    floor; the position update uses the speed at the start of the step, so nothing ever moves backwards.
    """

    #: The kinematic integration ``Vehicle.step``; the fast simulation layer swaps in its bit-identical one.
    integrate = Vehicle.step

    def step(self, dt: float) -> None:
        self.timer += dt  # IDMVehicle.step: the lane-change timer, then Vehicle.step
        self.integrate(dt)
        self.speed = max(self.speed, 0.0)


def safe_entry_speed(gap: float, ego_speed: float) -> float:
    """Highest speed (m/s) at which a car entering ``gap`` metres (bumper to bumper) behind the ego can still stop
    behind it if the ego brakes to a standstill at once: reaction distance + its braking distance must fit in the
    gap + the ego's own braking distance."""
    room = max(gap, 0.0) + max(ego_speed, 0.0) ** 2 / (2 * EGO_BRAKING)
    # v·t_r + v²/(2b) = room  →  v = b·(−t_r + sqrt(t_r² + 2·room/b))
    b, t_r = SPAWN_BRAKING, SPAWN_REACTION
    return float(b * (-t_r + np.sqrt(t_r**2 + 2 * room / b)))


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
        network.add_lane(*MAIN_EDGE, StraightLane([0.0, y], [ROAD_LENGTH, y], width=LANE_WIDTH,
                                                  line_types=(left, right), speed_limit=speed_limit))
    if ramp is not None:
        y = lanes_count * LANE_WIDTH
        network.add_lane(*RAMP_EDGE, StraightLane([ramp.start, y], [ramp.end, y], width=LANE_WIDTH,
                                                  line_types=(LineType.STRIPED, LineType.CONTINUOUS_LINE),
                                                  forbidden=False, speed_limit=speed_limit))
    return Road(network=network, np_random=np_random, record_history=False)


def traffic_speed(road: Road, ego) -> float:
    """Mean speed (m/s) of the vehicles within :data:`TRAFFIC_WINDOW` m of the ego along x; the ego's own
    speed on an empty stretch."""
    nearby = [v.speed for v in road.vehicles if v is not ego and abs(v.position[0] - ego.position[0]) < TRAFFIC_WINDOW]
    return float(np.mean(nearby)) if nearby else float(ego.speed)


def main_lane(lane: int) -> tuple[str, str, int]:
    return (*MAIN_EDGE, lane)


def lane_is_free(road: Road, lane_index, x: float, gap: float = MIN_SPAWN_GAP) -> bool:
    """No vehicle on ``lane_index`` has its centre within ``gap`` + a car length of ``x``."""
    for v in road.vehicles:
        if v.lane_index == lane_index and abs(v.position[0] - x) < gap + v.LENGTH:
            return False
    return True


def spawn_vehicle(road: Road, lane_index, x: float, speed: float, vehicle_class=TrafficVehicle) -> IDMVehicle:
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
    window stays populated where it matters — but never faster than :func:`safe_entry_speed` for their gap.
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
        if not front:  # never a car that cannot stop behind the ego (25 m/s traffic behind a stopped ego could not)
            gap = ego.position[0] - x - (ego.LENGTH + IDMVehicle.LENGTH) / 2
            speed = min(speed, safe_entry_speed(gap, ego.speed))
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
