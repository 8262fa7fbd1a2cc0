"""cut-in: an adversary in the next lane holds a small gap ahead of the ego, cuts in and brakes, while a
weak-braking follower sits behind the ego (the combination scenario: braking hard for the cut-in has a price)."""

from __future__ import annotations

from focalad_rl.envs.adversaries import ParamRange, ScriptedVehicle
from focalad_rl.envs.base_env import FocalADEnv
from focalad_rl.envs.placement import adjacent_lane, random_lane
from focalad_rl.envs.registry import Scenario
from focalad_rl.envs.road import main_lane
from focalad_rl.envs.scenarios.tailgate import TailgateVehicle

#: mild → severe ends (envs/adversaries.py: how an episode draws between them)
PARAMS = {
    "time_gap": ParamRange(1.2, 0.3, "s", "bumper gap (x ego speed) the adversary holds ahead of the ego and "
                                        "cuts in with"),
    "trigger_time": ParamRange(3.0, 1.0, "s", "earliest cut-in time after the episode starts"),
    "lateral_time": ParamRange(3.0, 1.0, "s", "duration of the lane change"),
    "brake_decel": ParamRange(2.0, 8.0, "m/s^2", "braking from the moment its centre crosses into the ego lane"),
    "brake_duration": ParamRange(1.0, 3.0, "s", "how long it brakes"),
    "follower_headway": ParamRange(2.0, 0.3, "s", "combination: a weak-braking follower this close behind the "
                                                  "ego"),
    "follower_brake": ParamRange(6.0, 3.5, "m/s^2", "the follower's strongest braking"),
}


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


def place(env, p, rng):
    ego, v = env.vehicle, env.config["ego_speed"]
    lane = ego.lane_index[2]
    side = adjacent_lane(env, lane, rng)
    # 10 m short of its station ahead of the ego: it closes that during the warm-up (CutInVehicle.station_keep)
    x = ego.position[0] + ego.LENGTH + p["time_gap"] * v - 10.0
    adversary = env.add_scripted(CutInVehicle, main_lane(side), x, v, p)
    # the combination: a weak-braking follower behind the ego, so braking hard for the cut-in has a price
    behind = ego.position[0] - ego.LENGTH - p["follower_headway"] * v
    follower = env.add_scripted(TailgateVehicle, main_lane(lane), behind, v,
                                {"headway": p["follower_headway"], "max_brake": p["follower_brake"]},
                                role="adversary-follower")
    follower.configure_tailgater()
    return adversary, [(lane, behind - 30, ego.position[0] + 90), (side, x - 30, x + 80)]


SCENARIO = Scenario("cut-in", label="yield to a cut-in", ego_lane=random_lane, place=place, params=PARAMS)


class CutInEnv(FocalADEnv):
    """An adversary in the next lane holds a small gap ahead of the ego, cuts in and brakes, while a weak-braking
    follower sits behind the ego (the combination scenario)."""

    SCENARIO = SCENARIO
