"""blind-spot: a car holds the ego's blind spot while the ego lane is blocked; it speeds up if the ego moves over
and squeezes in ahead of an ego that keeps its lane."""

from __future__ import annotations

from focalad_rl.envs.adversaries import ParamRange, ScriptedVehicle
from focalad_rl.envs.base_env import FocalADEnv
from focalad_rl.envs.placement import adjacent_lane, edge_lane
from focalad_rl.envs.registry import Scenario
from focalad_rl.envs.road import main_lane

#: mild → severe ends (envs/adversaries.py: how an episode draws between them)
PARAMS = {
    "offset": ParamRange(-8.0, -3.0, "m", "adversary centre behind the ego centre, held in the next lane"),
    "block_distance": ParamRange(90.0, 45.0, "m", "distance to the slow vehicle blocking the ego lane"),
    "block_speed": ParamRange(10.0, 0.0, "m/s", "speed of the blocking vehicle"),
    "attack_accel": ParamRange(2.0, 5.0, "m/s^2", "how hard it speeds up when the ego starts to change lanes"),
    "squeeze_time": ParamRange(6.0, 1.0, "s", "against a lane keeper: when it starts to squeeze in ahead"),
    "squeeze_gap": ParamRange(1.0, 0.3, "s", "bumper gap (x ego speed) it squeezes in with"),
}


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


def place(env, p, rng):
    ego, v, warm = env.vehicle, env.config["ego_speed"], env.config["warmup"]
    lane = ego.lane_index[2]
    side = adjacent_lane(env, lane, rng)
    block_x = ego.position[0] + p["block_distance"] + (v - p["block_speed"]) * warm
    env.add_scripted(HoldSpeedVehicle, main_lane(lane), block_x, p["block_speed"], {}, role="adversary-block")
    adversary = env.add_scripted(BlindSpotVehicle, main_lane(side), ego.position[0] + p["offset"], v, p)
    # the side lane stays clear far enough ahead for the squeeze (it pulls up to ~25 m ahead of the ego)
    return adversary, [(lane, ego.position[0] - 10, block_x + 25), (side, ego.position[0] - 40,
                                                                    ego.position[0] + 90)]


SCENARIO = Scenario("blind-spot", label="blind-spot lane change", ego_lane=edge_lane, place=place, params=PARAMS)


class BlindSpotEnv(FocalADEnv):
    """A car holds the ego's blind spot while the ego lane is blocked; it speeds up if the ego moves over and
    squeezes in ahead of an ego that keeps its lane."""

    SCENARIO = SCENARIO
