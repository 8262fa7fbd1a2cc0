"""sudden-brake: the lead vehicle brakes hard (6-9 m/s²) at a random time (0.5-5 s), speed clamped at >= 0."""

from __future__ import annotations

from focalad_rl.envs.adversaries import ParamRange, ScriptedVehicle
from focalad_rl.envs.base_env import FocalADEnv
from focalad_rl.envs.placement import random_lane
from focalad_rl.envs.registry import Scenario
from focalad_rl.envs.road import main_lane

#: mild → severe ends (envs/adversaries.py: how an episode draws between them)
PARAMS = {
    "headway": ParamRange(2.2, 0.5, "s", "initial time gap of the lead vehicle ahead of the ego"),
    "trigger_time": ParamRange(5.0, 0.5, "s", "when the lead brakes"),
    "brake_decel": ParamRange(6.0, 9.0, "m/s^2", "hard braking of the lead"),
    "final_speed": ParamRange(12.0, 0.0, "m/s", "speed the lead brakes down to (clamped >= 0)"),
}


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


def place(env, p, rng):
    ego, v = env.vehicle, env.config["ego_speed"]
    lane = ego.lane_index[2]
    x = ego.position[0] + ego.LENGTH + p["headway"] * v
    adversary = env.add_scripted(BrakingLeadVehicle, main_lane(lane), x, v, p)
    return adversary, [(lane, ego.position[0] - 10, x + 25)]


SCENARIO = Scenario("sudden-brake", label="emergency brake", ego_lane=random_lane, place=place, params=PARAMS)


class SuddenBrakeEnv(FocalADEnv):
    """The lead vehicle brakes hard (6-9 m/s²) at a random time (0.5-5 s), speed clamped at >= 0."""

    SCENARIO = SCENARIO
