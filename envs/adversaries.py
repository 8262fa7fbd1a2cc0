"""Adversarial agents: parameter ranges, per-episode sampling, and the scripted vehicles.

Every adversary parameter has a *mild* and a *severe* end. An episode draws ``t = clip(difficulty + (u - 0.5) / 2,
0, 1)`` with ``u ~ U(0, 1)`` from the episode's RNG and uses ``mild + t * (severe - mild)``: difficulty 0.5 spans
the middle half of each range, 0 the mild quarter, 1 the severe quarter. ``config["adversary"]`` fixes any
parameter by name (checked against its range). The drawn values go into ``info["adversary"]`` and the logs.

The adversaries are IDM vehicles whose ``act`` follows a small phase script and falls back to IDM; they are
created directly with their parameters, never through ``randomize_behavior`` (which would overwrite them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from highway_env.vehicle.kinematics import Vehicle

from focalad_rl.envs.numeric import clip_value
from focalad_rl.envs.road import TrafficVehicle


@dataclass(frozen=True)
class ParamRange:
    mild: float
    severe: float
    unit: str
    doc: str

    @property
    def bounds(self) -> tuple[float, float]:
        return min(self.mild, self.severe), max(self.mild, self.severe)


#: Widened ranges (docs/adversaries.md: old → new): the mild ends are the old ones, the severe
#: ends reach draws a rule-based lane keeper cannot survive while the lookahead expert still can.
PARAMS: dict[str, dict[str, ParamRange]] = {
    "cut-in": {
        "time_gap": ParamRange(1.2, 0.3, "s", "bumper gap (x ego speed) the adversary holds ahead of the ego and "
                                            "cuts in with"),
        "trigger_time": ParamRange(3.0, 1.0, "s", "earliest cut-in time after the episode starts"),
        "lateral_time": ParamRange(3.0, 1.0, "s", "duration of the lane change"),
        "brake_decel": ParamRange(2.0, 8.0, "m/s^2", "braking from the moment its centre crosses into the ego lane"),
        "brake_duration": ParamRange(1.0, 3.0, "s", "how long it brakes"),
        "follower_headway": ParamRange(2.0, 0.3, "s", "combination: a weak-braking follower this close behind the "
                                                      "ego"),
        "follower_brake": ParamRange(6.0, 3.5, "m/s^2", "the follower's strongest braking"),
    },
    "sudden-brake": {
        "headway": ParamRange(2.2, 0.5, "s", "initial time gap of the lead vehicle ahead of the ego"),
        "trigger_time": ParamRange(5.0, 0.5, "s", "when the lead brakes"),
        "brake_decel": ParamRange(6.0, 9.0, "m/s^2", "hard braking of the lead"),
        "final_speed": ParamRange(12.0, 0.0, "m/s", "speed the lead brakes down to (clamped >= 0)"),
    },
    "tailgate": {
        "headway": ParamRange(0.8, 0.3, "s", "time gap the tailgater keeps behind the ego"),
        "max_brake": ParamRange(6.0, 2.5, "m/s^2", "the tailgater's strongest braking"),
        "trigger_time": ParamRange(4.0, 1.0, "s", "when traffic ahead starts to slow"),
        "slow_decel": ParamRange(2.0, 8.0, "m/s^2", "deceleration of the traffic ahead"),
        "slow_speed": ParamRange(18.0, 0.0, "m/s", "speed the traffic ahead slows to"),
        "lead_headway": ParamRange(2.0, 1.0, "s", "initial time gap of the slowing traffic ahead of the ego"),
    },
    "blind-spot": {
        "offset": ParamRange(-8.0, -3.0, "m", "adversary centre behind the ego centre, held in the next lane"),
        "block_distance": ParamRange(90.0, 45.0, "m", "distance to the slow vehicle blocking the ego lane"),
        "block_speed": ParamRange(10.0, 0.0, "m/s", "speed of the blocking vehicle"),
        "attack_accel": ParamRange(2.0, 5.0, "m/s^2", "how hard it speeds up when the ego starts to change lanes"),
        "squeeze_time": ParamRange(6.0, 1.0, "s", "against a lane keeper: when it starts to squeeze in ahead"),
        "squeeze_gap": ParamRange(1.0, 0.3, "s", "bumper gap (x ego speed) it squeezes in with"),
    },
    "merge": {
        "merge_time": ParamRange(5.0, 3.0, "s", "when the on-ramp vehicle starts merging"),
        "time_gap": ParamRange(1.2, 0.2, "s", "gap it leaves ahead of the ego when it merges"),
        "speed_deficit": ParamRange(2.0, 10.0, "m/s", "how much slower than the ego it drives"),
        "lateral_time": ParamRange(3.0, 1.0, "s", "duration of the merge"),
    },
}

#: the ranges before they were widened, for the old → new difficulty table (docs/adversaries.md)
PARAMS_BEFORE_14: dict[str, dict[str, tuple[float, float]]] = {
    "cut-in": {"time_gap": (1.2, 0.4), "trigger_time": (3.0, 1.0), "lateral_time": (3.0, 1.2),
               "brake_decel": (2.0, 6.0), "brake_duration": (1.0, 3.0)},
    "sudden-brake": {"headway": (2.2, 1.0), "trigger_time": (5.0, 1.0), "brake_decel": (6.0, 9.0),
                     "final_speed": (12.0, 0.0)},
    "tailgate": {"headway": (0.8, 0.3), "max_brake": (6.0, 3.5), "trigger_time": (4.0, 1.0),
                 "slow_decel": (2.0, 4.0), "slow_speed": (18.0, 8.0)},
    "blind-spot": {"offset": (-8.0, -3.0), "block_distance": (90.0, 55.0), "block_speed": (10.0, 0.0),
                   "attack_accel": (2.0, 5.0)},
    "merge": {"merge_time": (5.0, 3.0), "time_gap": (1.2, 0.3), "speed_deficit": (2.0, 7.0),
              "lateral_time": (3.0, 1.5)},
}


def sample_params(scenario: str, difficulty: float, rng: np.random.Generator,
                  overrides: dict[str, float] | None = None) -> dict[str, float]:
    """Draw one episode's adversary parameters (see the module docstring for the rule)."""
    specs = PARAMS[scenario]
    overrides = dict(overrides or {})
    unknown = sorted(set(overrides) - set(specs))
    if unknown:
        raise ValueError(f"adversary parameter '{unknown[0]}' is unknown for scenario '{scenario}' "
                         f"(known: {', '.join(specs)})")
    params = {}
    for name, spec in specs.items():
        t = float(np.clip(difficulty + (rng.random() - 0.5) / 2, 0.0, 1.0))  # always drawn: same RNG stream
        value = spec.mild + t * (spec.severe - spec.mild)
        if name in overrides:
            value = overrides[name]
            low, high = spec.bounds
            if not isinstance(value, (int, float)) or not np.isfinite(value) or not low <= value <= high:
                raise ValueError(f"adversary parameter '{name}' = {value!r} is out of range [{low}, {high}] "
                                 f"{spec.unit}")
        params[name] = float(value)
    return params


class ScriptedVehicle(TrafficVehicle):
    """An IDM vehicle following a phase script; ``clock`` counts seconds since the episode start."""

    def __init__(self, road, position, heading=0.0, speed=0.0, *, ego=None, params=None, clock=0.0):
        super().__init__(road, position, heading, speed, enable_lane_change=False)
        self.ego = ego
        self.params = dict(params or {})
        self.clock = clock
        self.phase = "wait"
        self.role = "adversary"

    def step(self, dt: float) -> None:
        super().step(dt)
        self.clock += dt

    def act(self, action=None) -> None:
        if self.crashed:
            return
        command = self.script()
        if command is None:
            super().act()
            return
        steering, acceleration = command
        if self.speed + acceleration * self._dt < 0.0:
            acceleration = -self.speed / self._dt  # brake to a stop, never reverse
        Vehicle.act(self, {"steering": float(steering), "acceleration": float(acceleration)})

    _dt = 0.1  # s; set by the env to 1 / simulation_frequency

    def script(self) -> tuple[float, float] | None:
        """(steering, acceleration) for this step, or None to drive as plain IDM."""
        return None

    def cruise(self, target_speed: float) -> float:
        """Speed control towards ``target_speed`` that still never runs into the vehicle ahead (IDM bound)."""
        front, _ = self.road.neighbour_vehicles(self, self.lane_index)
        return min(self.speed_control(target_speed), self.acceleration(ego_vehicle=self, front_vehicle=front))

    def keep_lane(self) -> float:
        return float(clip_value(self.steering_control(self.target_lane_index), -self.MAX_STEERING_ANGLE,
                                self.MAX_STEERING_ANGLE))

    def gap_ahead_of_ego(self) -> float:
        """Bumper gap (m) from the ego's front to this vehicle's rear, along the road (negative: not ahead)."""
        return float(self.position[0] - self.ego.position[0]) - (self.LENGTH + self.ego.LENGTH) / 2

    def lateral_offset_to(self, lane_index) -> float:
        return float(self.road.network.get_lane(lane_index).local_coordinates(self.position)[1])

    def station_keep(self, gap: float) -> float:
        """Acceleration that brings the bumper gap ahead of the ego to ``gap`` (m) at the ego's speed, whatever
        that speed is (a PD law, 4 m/s² up, 6 m/s² down), never running into the vehicle ahead (IDM bound)."""
        error = self.gap_ahead_of_ego() - gap
        wanted = float(np.clip(-0.6 * error + 1.2 * (self.ego.speed - self.speed), -6.0, 4.0))
        front, _ = self.road.neighbour_vehicles(self, self.lane_index)
        return min(wanted, self.acceleration(ego_vehicle=self, front_vehicle=front))

    def start_lane_change(self, lane_index, lateral_time: float) -> None:
        self.target_lane_index = lane_index
        self.KP_LATERAL = 3.0 / lateral_time  # ~3 time constants to settle in the new lane


class CutInVehicle(ScriptedVehicle):
    """Holds ``time_gap`` ahead of the ego in the next lane (whatever the ego's speed), cuts in from
    ``trigger_time``, brakes from the moment its centre crosses into the ego lane, then dawdles."""

    CROSSING = 2.0  # m from the ego lane's centre: its centre is over the lane line

    def script(self):
        p = self.params
        if self.phase == "wait":
            wanted = p["time_gap"] * self.ego.speed
            ready = self.clock >= p["trigger_time"] and abs(self.gap_ahead_of_ego() - wanted) < 2.0
            late = self.clock >= p["trigger_time"] + 4.0 and self.gap_ahead_of_ego() > 2.0
            if ready or late:
                self.phase, self.hold_speed = "cut", self.speed
                self.start_lane_change(self.ego.lane_index, p["lateral_time"])
            else:
                return self.keep_lane(), self.station_keep(wanted)
        if self.phase == "cut":
            if abs(self.lateral_offset_to(self.target_lane_index)) < self.CROSSING:
                self.phase, self.phase_start = "brake", self.clock
            else:
                return self.keep_lane(), self.speed_control(self.hold_speed)
        if self.phase == "brake":
            if self.clock - self.phase_start >= p["brake_duration"]:
                self.phase, self.phase_start, self.hold_speed = "hold", self.clock, self.speed
            return self.keep_lane(), -p["brake_decel"]
        if self.phase == "hold" and self.clock - self.phase_start < 4.0:
            return self.keep_lane(), self.cruise(self.hold_speed)
        self.target_speed = self.hold_speed  # afterwards: ordinary IDM at the reduced speed
        return None


class BrakingLeadVehicle(ScriptedVehicle):
    """Drives at its initial speed, then brakes at ``brake_decel`` down to ``final_speed`` and stays there."""

    def script(self):
        p = self.params
        if self.phase == "wait":
            if self.clock < p["trigger_time"]:
                return self.keep_lane(), self.cruise(self.target_speed)
            self.phase = "brake"
        if self.phase == "brake":
            if self.speed <= p["final_speed"] + 1e-6:
                self.phase = "hold"
            else:
                return self.keep_lane(), -p["brake_decel"]
        return self.keep_lane(), self.cruise(p["final_speed"])


class TailgateVehicle(ScriptedVehicle):
    """An IDM follower with a very short headway and weak brakes, glued to the ego's bumper."""

    def configure_tailgater(self) -> None:
        self.TIME_WANTED = self.params["headway"]
        self.DISTANCE_WANTED = 1.0 + self.LENGTH
        self.COMFORT_ACC_MIN = -self.params["max_brake"]
        self.ACC_MAX = self.params["max_brake"]
        self.COMFORT_ACC_MAX = 4.0

    def script(self):
        front, _ = self.road.neighbour_vehicles(self, self.lane_index)
        acceleration = self.acceleration(ego_vehicle=self, front_vehicle=front)
        return self.keep_lane(), float(clip_value(acceleration, -self.params["max_brake"], self.COMFORT_ACC_MAX))


class HoldSpeedVehicle(ScriptedVehicle):
    """Holds the speed it is given (a slow or stopped obstacle car); never changes lanes."""

    def script(self):
        return self.keep_lane(), self.cruise(self.target_speed)


class BlindSpotVehicle(ScriptedVehicle):
    """Sits in the ego's blind spot in the next lane. If the ego moves over, it speeds up to close the gap; if the
    ego keeps its lane, from ``squeeze_time`` it pulls ahead and squeezes in ``squeeze_gap`` ahead of it, then
    drives as IDM behind the car that blocks the ego lane."""

    SQUEEZE_LATERAL_TIME = 1.5  # s

    def script(self):
        p = self.params
        lane = self.road.network.get_lane(self.lane_index)
        ego_lateral = lane.local_coordinates(self.ego.position)[1]
        moved_towards = lane.width_at(0) - abs(ego_lateral) > 0.3  # m: more than lane-keeping jitter
        ego_coming = moved_towards or self.ego.target_lane_index == self.lane_index
        if self.phase == "wait" and ego_coming and self.clock >= 0.0:
            self.phase = "attack"
        if self.phase == "wait" and self.clock >= p["squeeze_time"]:
            self.phase = "squeeze"
        front, _ = self.road.neighbour_vehicles(self, self.lane_index)
        idm = self.acceleration(ego_vehicle=self, front_vehicle=front)
        if self.phase == "attack":
            return self.keep_lane(), min(p["attack_accel"], idm)
        if self.phase == "squeeze":
            if ego_coming:
                self.phase = "attack"
                return self.keep_lane(), min(p["attack_accel"], idm)
            wanted = p["squeeze_gap"] * self.ego.speed
            if abs(self.gap_ahead_of_ego() - wanted) < 2.0 and self.gap_ahead_of_ego() > 1.0:
                self.phase = "in"
                self.start_lane_change(self.ego.lane_index, self.SQUEEZE_LATERAL_TIME)
            else:
                return self.keep_lane(), self.station_keep(wanted)
        if self.phase == "in":
            return None  # IDM in the ego lane: it brakes for the blocking car like anyone would, just later
        # hold the offset behind the ego
        rel = float(self.position[0] - self.ego.position[0])
        wanted = self.ego.speed + 0.8 * (p["offset"] - rel)
        return self.keep_lane(), min(self.speed_control(wanted), idm)


class MergingVehicle(ScriptedVehicle):
    """Drives the on-ramp slower than the ego and merges into the ego lane at ``merge_time`` without yielding."""

    def script(self):
        p = self.params
        if self.phase == "wait":
            if self.clock < p["merge_time"]:
                return self.keep_lane(), self.cruise(self.target_speed)
            self.phase, self.target_lane_index = "merge", self.merge_lane
            self.KP_LATERAL = 3.0 / p["lateral_time"]
        if self.phase == "merge" and abs(self.lateral_offset_to(self.target_lane_index)) < 0.5:
            self.phase = "merged"
        return self.keep_lane(), self.speed_control(self.target_speed)

