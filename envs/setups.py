"""Where each scenario starts the ego and places its adversaries, and which stretches of road stay clear.

Placement is computed so that the situation the parameters describe holds at the *first decision* (after the
warm-up): e.g. a blocking car is ``block_distance`` ahead at t = 0, a merging car reaches ``time_gap`` ahead of
the ego at ``merge_time``. Each scenario also names stretches of road the background traffic must leave empty.
``FocalADEnv._reset`` (envs/base_env.py) looks the episode's scenario up in :data:`SETUPS`; a setup only calls
the env it is given (its config, ego and ``add_scripted``), so this module imports no env class.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from focalad_rl.envs import adversaries as A
from focalad_rl.envs.road import RAMP_EDGE, Ramp, main_lane

EGO_START_X = 200.0  # m from the road's start, so the window behind the ego is on the road


@dataclass(frozen=True)
class Setup:
    ego_lane: Callable  # (env, rng) -> lane id
    place: Callable  # (env, params, rng) -> (principal adversary or None, keep_clear list)


def _random_lane(env, rng) -> int:
    return int(rng.integers(env.config["lanes_count"]))


def _edge_lane(env, rng) -> int:
    return 0 if rng.random() < 0.5 else env.config["lanes_count"] - 1


def _rightmost(env, rng) -> int:
    return env.config["lanes_count"] - 1


def _adjacent(env, lane: int, rng) -> int:
    options = [n for n in (lane - 1, lane + 1) if 0 <= n < env.config["lanes_count"]]
    return options[int(rng.integers(len(options)))]


def _place_nominal(env, params, rng):
    return None, []


def _place_cut_in(env, p, rng):
    ego, v = env.vehicle, env.config["ego_speed"]
    lane = ego.lane_index[2]
    side = _adjacent(env, lane, rng)
    # 10 m short of its station ahead of the ego: it closes that during the warm-up (CutInVehicle.station_keep)
    x = ego.position[0] + ego.LENGTH + p["time_gap"] * v - 10.0
    adversary = env.add_scripted(A.CutInVehicle, main_lane(side), x, v, p)
    # the combination: a weak-braking follower behind the ego, so braking hard for the cut-in has a price
    behind = ego.position[0] - ego.LENGTH - p["follower_headway"] * v
    follower = env.add_scripted(A.TailgateVehicle, main_lane(lane), behind, v,
                                {"headway": p["follower_headway"], "max_brake": p["follower_brake"]},
                                role="adversary-follower")
    follower.configure_tailgater()
    return adversary, [(lane, behind - 30, ego.position[0] + 90), (side, x - 30, x + 80)]


def _place_sudden_brake(env, p, rng):
    ego, v = env.vehicle, env.config["ego_speed"]
    lane = ego.lane_index[2]
    x = ego.position[0] + ego.LENGTH + p["headway"] * v
    adversary = env.add_scripted(A.BrakingLeadVehicle, main_lane(lane), x, v, p)
    return adversary, [(lane, ego.position[0] - 10, x + 25)]


def _place_tailgate(env, p, rng):
    ego, v = env.vehicle, env.config["ego_speed"]
    lane = ego.lane_index[2]
    behind = ego.position[0] - ego.LENGTH - p["headway"] * v
    tailgater = env.add_scripted(A.TailgateVehicle, main_lane(lane), behind, v, p)
    tailgater.configure_tailgater()
    lead_x = ego.position[0] + ego.LENGTH + p["lead_headway"] * v
    lead_params = {"trigger_time": p["trigger_time"], "brake_decel": p["slow_decel"], "final_speed": p["slow_speed"]}
    env.add_scripted(A.BrakingLeadVehicle, main_lane(lane), lead_x, v, lead_params, role="adversary-lead")
    return tailgater, [(lane, behind - 30, lead_x + 25)]


def _place_blind_spot(env, p, rng):
    ego, v, warm = env.vehicle, env.config["ego_speed"], env.config["warmup"]
    lane = ego.lane_index[2]
    side = _adjacent(env, lane, rng)
    block_x = ego.position[0] + p["block_distance"] + (v - p["block_speed"]) * warm
    env.add_scripted(A.HoldSpeedVehicle, main_lane(lane), block_x, p["block_speed"], {}, role="adversary-block")
    adversary = env.add_scripted(A.BlindSpotVehicle, main_lane(side), ego.position[0] + p["offset"], v, p)
    # the side lane stays clear far enough ahead for the squeeze (it pulls up to ~25 m ahead of the ego)
    return adversary, [(lane, ego.position[0] - 10, block_x + 25), (side, ego.position[0] - 40,
                                                                    ego.position[0] + 90)]


def _merge_geometry(env, p) -> tuple[float, float]:
    """(spawn x of the merging car, ramp end x) for the parameters ``p``."""
    v, warm, length = env.config["ego_speed"], env.config["warmup"], 5.0
    deficit = p["speed_deficit"]
    offset_t0 = length + p["time_gap"] * v + deficit * p["merge_time"]
    spawn_x = EGO_START_X + offset_t0 + deficit * warm
    end_x = spawn_x + (v - deficit) * (warm + p["merge_time"] + p["lateral_time"]) + 40.0
    return spawn_x, end_x


def _place_merge(env, p, rng):
    ego, v = env.vehicle, env.config["ego_speed"]
    lane = ego.lane_index[2]
    spawn_x, _ = _merge_geometry(env, p)
    adversary = env.add_scripted(A.MergingVehicle, (*RAMP_EDGE, 0), spawn_x, v - p["speed_deficit"], p)
    adversary.merge_lane = main_lane(lane)
    return adversary, [(lane, ego.position[0] - 10, spawn_x + 60)]


def ramp_for(env, scenario: str, params: dict) -> Ramp | None:
    if scenario != "merge":
        return None
    _, end_x = _merge_geometry(env, params)
    return Ramp(start=EGO_START_X - 100.0, end=end_x)


SETUPS: dict[str, Setup] = {
    "nominal": Setup(_random_lane, _place_nominal),
    "cut-in": Setup(_random_lane, _place_cut_in),
    "sudden-brake": Setup(_random_lane, _place_sudden_brake),
    "tailgate": Setup(_random_lane, _place_tailgate),
    "blind-spot": Setup(_edge_lane, _place_blind_spot),
    "merge": Setup(_rightmost, _place_merge),
}
