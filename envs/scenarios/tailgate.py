"""tailgate: an aggressive, weak-braking follower sits at a very short headway while traffic ahead slows."""

from __future__ import annotations

from focalad_rl.envs.adversaries import ParamRange, ScriptedVehicle
from focalad_rl.envs.base_env import FocalADEnv
from focalad_rl.envs.numeric import clip_value
from focalad_rl.envs.placement import random_lane
from focalad_rl.envs.registry import Scenario
from focalad_rl.envs.road import main_lane
from focalad_rl.envs.scenarios.sudden_brake import BrakingLeadVehicle

#: mild → severe ends (envs/adversaries.py: how an episode draws between them)
PARAMS = {
    "headway": ParamRange(0.8, 0.3, "s", "time gap the tailgater keeps behind the ego"),
    "max_brake": ParamRange(6.0, 2.5, "m/s^2", "the tailgater's strongest braking"),
    "trigger_time": ParamRange(4.0, 1.0, "s", "when traffic ahead starts to slow"),
    "slow_decel": ParamRange(2.0, 8.0, "m/s^2", "deceleration of the traffic ahead"),
    "slow_speed": ParamRange(18.0, 0.0, "m/s", "speed the traffic ahead slows to"),
    "lead_headway": ParamRange(2.0, 1.0, "s", "initial time gap of the slowing traffic ahead of the ego"),
}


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


def place(env, p, rng):
    ego, v = env.vehicle, env.config["ego_speed"]
    lane = ego.lane_index[2]
    behind = ego.position[0] - ego.LENGTH - p["headway"] * v
    tailgater = env.add_scripted(TailgateVehicle, main_lane(lane), behind, v, p)
    tailgater.configure_tailgater()
    lead_x = ego.position[0] + ego.LENGTH + p["lead_headway"] * v
    lead_params = {"trigger_time": p["trigger_time"], "brake_decel": p["slow_decel"], "final_speed": p["slow_speed"]}
    env.add_scripted(BrakingLeadVehicle, main_lane(lane), lead_x, v, lead_params, role="adversary-lead")
    return tailgater, [(lane, behind - 30, lead_x + 25)]


SCENARIO = Scenario("tailgate", label="tailgater ahead-slowing", ego_lane=random_lane, place=place, params=PARAMS)


class TailgateEnv(FocalADEnv):
    """An aggressive, weak-braking follower sits at a very short headway while traffic ahead slows."""

    SCENARIO = SCENARIO
