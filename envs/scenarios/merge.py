"""merge: an on-ramp car, slower than the ego, merges into the ego lane without yielding."""

from __future__ import annotations

from focalad_rl.envs.adversaries import ParamRange, ScriptedVehicle
from focalad_rl.envs.base_env import FocalADEnv
from focalad_rl.envs.placement import EGO_START_X, rightmost_lane
from focalad_rl.envs.registry import Scenario
from focalad_rl.envs.road import RAMP_EDGE, Ramp, main_lane

#: mild → severe ends (envs/adversaries.py: how an episode draws between them)
PARAMS = {
    "merge_time": ParamRange(5.0, 3.0, "s", "when the on-ramp vehicle starts merging"),
    "time_gap": ParamRange(1.2, 0.2, "s", "gap it leaves ahead of the ego when it merges"),
    "speed_deficit": ParamRange(2.0, 10.0, "m/s", "how much slower than the ego it drives"),
    "lateral_time": ParamRange(3.0, 1.0, "s", "duration of the merge"),
}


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


def _geometry(env, p) -> tuple[float, float]:
    """(spawn x of the merging car, ramp end x) for the parameters ``p``."""
    v, warm, length = env.config["ego_speed"], env.config["warmup"], 5.0
    deficit = p["speed_deficit"]
    offset_t0 = length + p["time_gap"] * v + deficit * p["merge_time"]
    spawn_x = EGO_START_X + offset_t0 + deficit * warm
    end_x = spawn_x + (v - deficit) * (warm + p["merge_time"] + p["lateral_time"]) + 40.0
    return spawn_x, end_x


def ramp(env, p) -> Ramp:
    """The on-ramp: from 100 m behind the ego's start to where the merging car is past its merge."""
    _, end_x = _geometry(env, p)
    return Ramp(start=EGO_START_X - 100.0, end=end_x)


def place(env, p, rng):
    ego, v = env.vehicle, env.config["ego_speed"]
    lane = ego.lane_index[2]
    spawn_x, _ = _geometry(env, p)
    adversary = env.add_scripted(MergingVehicle, (*RAMP_EDGE, 0), spawn_x, v - p["speed_deficit"], p)
    adversary.merge_lane = main_lane(lane)
    return adversary, [(lane, ego.position[0] - 10, spawn_x + 60)]


SCENARIO = Scenario("merge", label="merge without yielding", ego_lane=rightmost_lane, place=place, params=PARAMS,
                    ramp=ramp)


class MergeEnv(FocalADEnv):
    """An on-ramp car, slower than the ego, merges into the ego lane without yielding."""

    SCENARIO = SCENARIO
