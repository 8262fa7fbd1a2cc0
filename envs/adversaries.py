"""What every adversary shares: parameter ranges, per-episode sampling and the scripted-vehicle base.

Each scenario file (envs/scenarios/) defines its own ranges (``PARAMS``) and scripted vehicles on top of these;
:data:`PARAMS` here is the registry's view of all of them (scenario → parameter → :class:`ParamRange`). The
severe ends reach draws a rule-based lane keeper cannot survive while the lookahead expert still can.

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

from focalad_rl.envs import registry
from focalad_rl.envs.numeric import clip_value
from focalad_rl.envs.road import TrafficVehicle


@dataclass(frozen=True)
class ParamRange:
    """One adversary parameter: its mild and severe ends (either may be the larger), unit and meaning."""

    mild: float
    severe: float
    unit: str
    doc: str

    @property
    def bounds(self) -> tuple[float, float]:
        return min(self.mild, self.severe), max(self.mild, self.severe)


#: adversarial scenario → parameter → ParamRange, over every registered scenario (a live view of the registry)
PARAMS = registry.PARAMS


def sample_params(scenario: registry.Scenario, difficulty: float, rng: np.random.Generator,
                  overrides: dict[str, float] | None = None) -> dict[str, float]:
    """Draw one episode's adversary parameters of ``scenario`` (see the module docstring for the rule)."""
    specs = scenario.params
    overrides = dict(overrides or {})
    unknown = sorted(set(overrides) - set(specs))
    if unknown:
        raise ValueError(f"adversary parameter '{unknown[0]}' is unknown for scenario '{scenario.name}' "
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
