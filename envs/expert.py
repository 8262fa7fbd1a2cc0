"""The privileged expert: IDM/MOBIL with the safety margins a careful driver adds.

highway-env's IDM only reacts to a vehicle once it is on the ego's lane, brakes at most 6 m/s², and MOBIL never
re-checks a lane change it has started. The expert differs in three privileged ways:

1. *Corridor leaders*: any vehicle ahead whose box overlaps the ego's lane corridor now, or will within
   ``CUT_IN_HORIZON`` at its current lateral speed, counts as a leader (so cut-ins and merges are seen early).
2. *Emergency braking*: on top of IDM it brakes as hard as needed (up to 9 m/s²) so that it could stop behind the
   point where the leader would stop at its current deceleration.
3. *Abort*: an ongoing lane change is abandoned when the target lane's follower closes in (blind-spot attacks).
"""

from __future__ import annotations

import math

import numpy as np
from highway_env.vehicle.kinematics import Vehicle

from focalad_rl.constants import CORRIDOR_MARGIN, MAX_BRAKING, STOP_MARGIN

CUT_IN_HORIZON = 1.2  # s of lateral extrapolation when deciding whether a neighbour enters the corridor
EMERGENCY_THRESHOLD = 1.0  # m/s²: below this required deceleration IDM alone is left in charge
MIN_REAR_GAP = 6.0  # m between the ego's rear and the target lane follower's front before it aborts


def corridor_leader(ego, lane_index) -> tuple[Vehicle | None, float]:
    """The closest vehicle ahead entering or inside the corridor of ``lane_index``, and its bumper gap (m)."""
    lane = ego.road.network.get_lane(lane_index)
    others = [v for v in ego.road.vehicles if v is not ego]
    if not others:
        return None, np.inf
    s_ego, _ = lane.local_coordinates(ego.position)
    heading = lane.heading_at(s_ego)
    if type(heading) in _FLOATS and heading == 0.0:  # every lane of the suite's roads
        found = _corridor_leader_along_x(ego, lane, others, s_ego)
        if found is not None:
            return found
    along = np.array([np.cos(heading), np.sin(heading)])
    lateral_dir = np.array([-along[1], along[0]])
    # one vectorised projection instead of a lane.local_coordinates call per vehicle (straight lanes here)
    states = np.array([(v.position[0], v.position[1], v.speed, v.heading, v.LENGTH, v.WIDTH) for v in others])
    lengths, widths = states[:, 4], states[:, 5]
    velocities = states[:, 2:3] * np.stack([np.cos(states[:, 3]), np.sin(states[:, 3])], axis=1)
    delta = states[:, 0:2] - lane.position(s_ego, 0.0)
    s = s_ego + delta @ along
    r = delta @ lateral_dir
    gap = s - s_ego - (ego.LENGTH + lengths) / 2
    r_future = r + (velocities @ lateral_dir) * CUT_IN_HORIZON
    reach = lane.width_at(s_ego) / 2 + CORRIDOR_MARGIN + widths / 2
    inside_now = np.abs(r) < reach
    entering = (np.abs(r_future) < reach) | (r * r_future < 0)  # crosses the centre within the horizon
    candidate = (s > s_ego) & (gap <= 150.0) & (inside_now | entering)
    if not candidate.any():
        return None, np.inf
    index = int(np.flatnonzero(candidate)[np.argmin(gap[candidate])])
    return others[index], float(gap[index])


_FLOATS = (float, np.float64)


def _corridor_leader_along_x(ego, lane, others, s_ego: float) -> tuple[Vehicle | None, float] | None:
    """The vectorised search above for a lane heading exactly 0, one vehicle at a time in Python floats.

    With ``along = [1, 0]`` and ``lateral_dir = [-0, 1]`` the projections ``delta @ along`` and
    ``delta @ lateral_dir`` are exactly ``dx`` and ``dy`` (up to the sign of a zero, which no comparison or
    returned gap can see), and the lateral velocity is exactly ``speed * sin(heading)``; every other
    operation is the same float64 arithmetic, element by element, with the same first-minimum rule. The
    lateral terms are only evaluated for vehicles the cheaper tests keep. Returns None (use the vectorised
    search) if a state is not finite, where the projections could differ (inf * 0).
    """
    origin_x, origin_y = lane.position(s_ego, 0.0).tolist()
    half_lane = lane.width_at(s_ego) / 2 + CORRIDOR_MARGIN
    ego_length = ego.LENGTH
    best, best_gap, total = None, None, s_ego + origin_x + origin_y
    for v in others:
        x, y = float(v.position[0]), float(v.position[1])
        speed, heading, length, width = float(v.speed), float(v.heading), float(v.LENGTH), float(v.WIDTH)
        total += x + y + speed + heading + length + width  # inf/NaN anywhere stays in the sum
        s = s_ego + (x - origin_x)
        gap = s - s_ego - (ego_length + length) / 2
        if not (s > s_ego and gap <= 150.0):
            continue
        if best_gap is not None and not gap < best_gap:
            continue  # cannot become the first minimum
        r = y - origin_y
        reach = half_lane + width / 2
        if not abs(r) < reach:
            r_future = r + (speed * float(np.sin(heading))) * CUT_IN_HORIZON
            if not (abs(r_future) < reach or r * r_future < 0):
                continue
        best, best_gap = v, gap
    if not math.isfinite(total):
        return None
    if best is None:
        return None, np.inf
    return best, float(best_gap)


def emergency_acceleration(ego, leader: Vehicle | None, gap: float) -> float | None:
    """Deceleration (negative, m/s²) needed to stop behind the leader's stopping point, or None if not needed."""
    if leader is None:
        return None
    speed = max(ego.speed, 0.0)
    leader_speed = max(float(np.dot(leader.velocity, ego.direction)), 0.0)
    leader_decel = max(-float(leader.action.get("acceleration", 0.0)), 0.5)
    leader_stop = leader_speed**2 / (2 * leader_decel)
    room = gap + leader_stop - STOP_MARGIN
    if room <= 0.1:
        return -MAX_BRAKING if speed > 0 else 0.0
    required = speed**2 / (2 * room)
    if required < EMERGENCY_THRESHOLD:
        return None
    return -min(required * 1.2, MAX_BRAKING)


def lane_change_unsafe(ego, lane_index) -> bool:
    """True when the follower in ``lane_index`` is too close or closing too fast to merge in front of."""
    lane = ego.road.network.get_lane(lane_index)
    s_ego, _ = lane.local_coordinates(ego.position)
    for other in ego.road.vehicles:
        if other is ego:
            continue
        s, r = lane.local_coordinates(other.position)
        if abs(r) > lane.width_at(s) / 2 + other.WIDTH / 2 or s > s_ego + ego.LENGTH:
            continue
        rear_gap = s_ego - s - (ego.LENGTH + other.LENGTH) / 2
        closing = float(np.dot(other.velocity - ego.velocity, lane.direction)) if hasattr(lane, "direction") \
            else other.speed - ego.speed
        if rear_gap < MIN_REAR_GAP + max(closing, 0.0) * 1.5:
            return True
    return False


def _lateral_direction(lane, s: float) -> np.ndarray:
    heading = lane.heading_at(s)
    return np.array([-np.sin(heading), np.cos(heading)])
