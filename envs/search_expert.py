"""The search expert: a privileged planner that tries lane × acceleration candidates in copies of the simulator.

At every decision (2 Hz) it plays candidates in order of preference, each in its own deep copy of the running
env (:func:`~focalad_rl.envs.lookahead.simulator_copy`: the copy carries the RNGs, so its future is the real one's
for as long as the ego does the same), and executes the first one that survives the horizon. A candidate is a
target lane (keep, left or right neighbour, lanes that exist) and a constant acceleration; in the copy it is
re-planned at every decision from the copy's own state and executed through the ordinary trajectory action (6
ego-frame waypoints, the tracker of :mod:`focalad_rl.envs.tracker`), exactly as a learned planner's plan is.
"Survives" = no termination (collision, leaving the road) within the horizon; reaching the episode's time limit
or the end of a finite road (a stock env's, ``_is_end_of_road``) inside it counts as surviving. When no candidate
survives, the one that survives longest is executed. The lanes are the ego's ``main_lanes`` (the env sets them).

The preference order is "fastest first, then lane changes, then braking" (:data:`PREFERENCE`): keep the lane at
mild speeds, then change lanes at mild speeds, then brake harder and harder in any lane. The horizon (4 s by
default) covers an adversary's manoeuvre from trigger to standstill (a cut-in of 1-3 s plus its braking, a lead
braking at 6-9 m/s² from 30 m/s). It is

* the **solvable bound** of the closed-loop tables (what a driver that sees the future can survive, with the
  ego's own dynamics and the waypoint interface, lane changes included; the lookahead expert keeps its lane),
* a **certificate** of adversary mining (:mod:`focalad_rl.evaluation.mining`): keep a draw only when it survives.

Cost: a copy plus up to ``horizon × 2`` decisions of simulation per tried candidate; in calm traffic the first
candidate survives (one copy per decision, as the lookahead expert), in a crisis up to all of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from focalad_rl import scene as S
from focalad_rl.envs.actions import trajectory_space
from focalad_rl.envs.lookahead import simulator_copy

HORIZON_S = 4.0  # s simulated per candidate
LATERAL_SPEED = 2.0  # m/s: a 4 m lane change in 2 s
MIN_RETURN_TIME = 1.0  # s: a small offset to the lane centre is closed no faster than this


@dataclass(frozen=True)
class Candidate:
    """One manoeuvre: ``lane_shift`` lanes from the lane the ego is heading for (-1 left, 0 keep, +1 right) at a
    constant ``acceleration`` (m/s²; positive up to the speed limit, negative down to a standstill)."""

    lane_shift: int
    acceleration: float

    @property
    def label(self) -> str:
        lane = {-1: "left", 0: "keep", 1: "right"}[self.lane_shift]
        return f"{lane}{self.acceleration:+g}"


#: fastest and lane keeping first, lane changes next, then harder and harder braking in any lane
PREFERENCE: tuple[Candidate, ...] = (
    Candidate(0, 1.5), Candidate(0, 0.0), Candidate(0, -1.0),
    Candidate(-1, 0.0), Candidate(1, 0.0), Candidate(-1, 1.5), Candidate(1, 1.5), Candidate(-1, -1.0),
    Candidate(1, -1.0),
    Candidate(0, -4.0), Candidate(-1, -4.0), Candidate(1, -4.0),
    Candidate(0, -8.0), Candidate(-1, -8.0), Candidate(1, -8.0),
)


def travelled(speed: float, acceleration: float, t: np.ndarray, top_speed: float) -> np.ndarray:
    """Distance (m) covered after ``t`` [K] s at constant ``acceleration`` from ``speed`` (m/s), the speed held
    once it reaches 0 (braking) or ``top_speed`` (speeding up)."""
    if acceleration > 0:
        t_sat = max(top_speed - speed, 0.0) / acceleration
    elif acceleration < 0:
        t_sat = max(speed, 0.0) / -acceleration
    else:
        t_sat = math.inf
    tau = np.minimum(t, t_sat)
    v_end = speed + acceleration * tau
    return speed * tau + 0.5 * acceleration * tau**2 + v_end * (t - tau)


def main_lanes_count(ego) -> int:
    """How many main lanes the road has: the lane ids of the ego's ``main_lanes`` (the lane indices the env lets
    the experts use: one edge on the suite's road, several in a row on a stock road such as merge-v0's)."""
    return len({index[2] for index in ego.main_lanes})


def heading_lane(ego) -> int:
    """The main lane (0 = leftmost) the ego is heading for: the lane its last plan ends in (``target_lane_index``,
    which the ego announces when a plan arrives), else the lane it is in."""
    for index in (ego.target_lane_index, ego.lane_index):
        if index is not None and tuple(index) in ego.main_lanes:
            return int(index[2])
    return min(max(int(ego.lane_index[2]), 0), main_lanes_count(ego) - 1)


def main_road_lane(sim, lane: int):
    """The road lane of main lane ``lane`` on the stretch the ego is on: of the ego's ``main_lanes`` with that id,
    the one whose extent holds the ego's position (else the nearest). Consecutive main edges are collinear
    straight lanes (merge-v0's are), so a plan read along one runs on into the next."""
    position = sim.vehicle.position
    lanes = [sim.road.network.get_lane(index) for index in sim.vehicle.main_lanes if index[2] == lane]
    if len(lanes) == 1:  # the suite's road
        return lanes[0]
    return min(lanes, key=lambda road_lane: _beyond(road_lane, position))


def _beyond(road_lane, position: np.ndarray) -> float:
    """Metres ``position`` lies before the lane's start or past its end; 0 alongside it."""
    s, _ = road_lane.local_coordinates(position)
    return max(-s, s - road_lane.length, 0.0)


def candidate_action(sim, candidate: Candidate, lane: int) -> np.ndarray:
    """The [12] ego-frame trajectory action (float32) that drives ``candidate`` towards main lane ``lane`` from the
    current state of ``sim`` (an unwrapped env): along the lane at the candidate's acceleration, moving over to the
    lane centre at :data:`LATERAL_SPEED`."""
    ego = sim.vehicle
    road_lane = main_road_lane(sim, lane)
    s0, lateral0 = road_lane.local_coordinates(ego.position)
    t = S.POLICY_DT * np.arange(1, S.PLAN_STEPS + 1)
    top_speed = max(float(sim.config["speed_limit"]), float(ego.speed))
    along = s0 + travelled(float(ego.speed), candidate.acceleration, t, top_speed)
    move_time = max(abs(lateral0) / LATERAL_SPEED, MIN_RETURN_TIME)
    lateral = lateral0 * (1.0 - np.clip(t / move_time, 0.0, 1.0))
    world = np.stack([road_lane.position(a, b) for a, b in zip(along, lateral)])
    plan, _ = S.world_to_ego(world, 0.0, ego.position, ego.heading)
    box = trajectory_space()
    return np.clip(plan.reshape(-1), box.low, box.high).astype(np.float32)


def rollout(env, candidate: Candidate, lane: int, steps: int, first_action: np.ndarray) -> float:
    """Play ``candidate`` (towards main lane ``lane``) for ``steps`` decisions in a copy of ``env``, its first
    decision with ``first_action``; returns the seconds until the copy's episode terminated, or ``inf`` when it
    survived the horizon (or reached its time limit or the end of the road inside it)."""
    sim = simulator_copy(env)
    dt = 1 / sim.config["policy_frequency"]
    for k in range(steps):
        action = first_action if k == 0 else candidate_action(sim, candidate, lane)
        sim.time += dt  # AbstractEnv.step without the observation, the reward and the info
        sim._simulate(action)
        if sim._is_terminated():
            return math.inf if sim._is_end_of_road() else k * dt  # a finite road's end is no failure
        if sim._is_truncated():
            break  # the episode's time limit inside the horizon: nothing can go wrong after it
    return math.inf


class SearchExpert:
    """The privileged search planner as a reusable component: ``plan(env)`` → [12] ego-frame action (float32).

    Args:
        horizon: seconds each candidate is simulated (rounded to decisions).
        candidates: the preference order (default :data:`PREFERENCE`).

    After a decision, ``last_choice`` is the executed candidate, ``last_tried`` how many candidates were played
    and ``last_future_failed`` whether none survived the horizon (the executed one survived longest).
    """

    name = "search-expert"

    def __init__(self, horizon: float = HORIZON_S, candidates: tuple[Candidate, ...] = PREFERENCE):
        if not candidates:
            raise ValueError("SearchExpert: candidates must not be empty")
        if not 0.5 <= horizon <= 20.0:
            raise ValueError(f"SearchExpert: horizon = {horizon} s is out of range [0.5, 20]")
        self.steps = round(horizon / S.POLICY_DT)
        self.candidates = tuple(candidates)
        self.last_choice: Candidate | None = None
        self.last_tried = 0
        self.last_future_failed = False

    def plan(self, env) -> np.ndarray:
        base = env.unwrapped
        ego = base.vehicle
        lanes_count = main_lanes_count(ego)
        lane = heading_lane(ego)
        at_top = ego.speed >= float(base.config["speed_limit"])
        best: tuple[float, Candidate, np.ndarray] | None = None
        self.last_tried = 0
        for candidate in self.candidates:
            target = lane + candidate.lane_shift
            if not 0 <= target < lanes_count or (candidate.acceleration > 0 and at_top):
                continue  # no such lane; or the same plan as holding the speed
            action = candidate_action(base, candidate, target)
            survived = rollout(env, candidate, target, self.steps, action)
            self.last_tried += 1
            if best is None or survived > best[0]:
                best = (survived, candidate, action)
            if survived == math.inf:
                break  # the first that survives, in order of preference
        survived, self.last_choice, action = best
        self.last_future_failed = survived < math.inf
        return action
