"""The suite's scenarios: where the ego starts, where each adversary is placed, and the registered env classes.

Placement is computed so that the situation the parameters describe holds at the *first decision* (after the
warm-up): e.g. a blocking car is ``block_distance`` ahead at t = 0, a merging car reaches ``time_gap`` ahead of
the ego at ``merge_time``. Each scenario also names stretches of road the background traffic must leave empty.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from gymnasium.utils import seeding

from focalad_rl import scene as S
from focalad_rl.envs import adversaries as A
from focalad_rl.envs.adversary_pool import PoolReader
from focalad_rl.envs.base_env import EGO_START_X, FocalADEnv
from focalad_rl.envs.road import RAMP_EDGE, Ramp, main_lane

ADVERSARIAL = tuple(s for s in S.SCENARIOS if s != "nominal")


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


class NominalEnv(FocalADEnv):
    """Multi-lane highway, IDM/MOBIL traffic in a window that travels with the ego."""

    SCENARIO = "nominal"


class CutInEnv(FocalADEnv):
    """An adversary in the next lane holds a small gap ahead of the ego, cuts in and brakes, while a weak-braking
    follower sits behind the ego (the combination scenario)."""

    SCENARIO = "cut-in"


class SuddenBrakeEnv(FocalADEnv):
    """The lead vehicle brakes hard (6-9 m/s²) at a random time (0.5-5 s), speed clamped at >= 0."""

    SCENARIO = "sudden-brake"


class TailgateEnv(FocalADEnv):
    """An aggressive, weak-braking follower sits at a very short headway while traffic ahead slows."""

    SCENARIO = "tailgate"


class BlindSpotEnv(FocalADEnv):
    """A car holds the ego's blind spot while the ego lane is blocked; it speeds up if the ego moves over and
    squeezes in ahead of an ego that keeps its lane."""

    SCENARIO = "blind-spot"


class MergeEnv(FocalADEnv):
    """An on-ramp car, slower than the ego, merges into the ego lane without yielding."""

    SCENARIO = "merge"


class AdversarialMixtureEnv(FocalADEnv):
    """Draws the scenario per episode: adversarial with ``adversarial_probability`` (types weighted by
    ``scenario_weights``, equal by default), nominal otherwise.

    A training curriculum sets ``curriculum = {"start": p0, "end": p1, "ramp_frames": F, "frames_done": f0}``:
    the probability then rises linearly from p0 to p1 over the first F decision steps *this env instance* takes
    (counted across episodes, starting at f0 so a resumed run continues), replacing ``adversarial_probability``.
    Counting per instance keeps the schedule exact in any collector backend, with no message to the workers.

    ``adversary_pool = {"file": F, "share": s}`` (envs/adversary_pool.py): with probability ``p × s`` (p the
    adversarial probability now) an episode replays a pool entry, chosen uniformly by the pool's own RNG, exactly
    as ``focalad/<scenario>-v0`` plays (scenario, seed, parameters); the other adversarial episodes are drawn
    as usual with the remaining probability, so the nominal share stays ``1 - p``. The mixture's own random
    stream continues after a pool episode as if it had not happened.
    """

    SCENARIO = "nominal"
    POOL_SALT = 0x9001  # the pool's choices get their own stream from the first seed

    def configure(self, config: dict | None) -> None:
        super().configure(config)
        self._curriculum = _check_curriculum(self.config.get("curriculum"))
        self._frames = self._curriculum["frames_done"] if self._curriculum else 0
        pool = self.config["adversary_pool"]
        self._pool = PoolReader(pool["file"]) if pool["file"] and pool["share"] > 0 else None
        self._pool_rng = np.random.default_rng(self.POOL_SALT)
        self._forced: dict | None = None  # the pool entry this episode replays
        self._resume_state = None  # the mixture stream's state to continue from after a pool episode
        weights = self.config.get("scenario_weights") or {name: 1.0 for name in ADVERSARIAL}
        for name, weight in weights.items():
            if name not in ADVERSARIAL:
                raise ValueError(f"env config 'scenario_weights.{name}' is not an adversarial scenario "
                                 f"(known: {', '.join(ADVERSARIAL)})")
            if not isinstance(weight, (int, float)) or not np.isfinite(weight) or weight < 0:
                raise ValueError(f"env config 'scenario_weights.{name}' = {weight!r} must be a number >= 0")
        if sum(weights.values()) <= 0:
            raise ValueError("env config 'scenario_weights' must have a positive total")
        self._weights = weights

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if self._resume_state is not None:  # a pool episode borrowed the stream: continue where it was
            self.np_random.bit_generator.state = self._resume_state
            self._resume_state = None
        if seed is not None:
            self._pool_rng = np.random.default_rng([int(seed), self.POOL_SALT])
        self._forced = None
        entries = self._pool.current() if self._pool is not None else []
        p = self.adversarial_probability() * self.config["adversary_pool"]["share"]
        if entries and self._pool_rng.random() < p:
            self._forced = entries[int(self._pool_rng.integers(len(entries)))]
        if self._forced is None:
            return super().reset(seed=seed, options=options)
        if seed is not None:  # what gymnasium's reset would have done with it, for the episodes after this one
            self._np_random, self._np_random_seed = seeding.np_random(seed)
        self._resume_state = self.np_random.bit_generator.state
        user_adversary = self.config["adversary"]
        self.config["adversary"] = dict(self._forced["adversary"])  # read once, while the scene is built
        try:
            return super().reset(seed=self._forced["seed"], options=options)
        finally:
            self.config["adversary"] = user_adversary

    def step(self, action):
        result = super().step(action)
        self._frames += 1
        return result

    def _unpooled_probability(self) -> float:
        """P(adversarial | not a pool episode): the total adversarial share stays ``adversarial_probability``."""
        p = self.adversarial_probability()
        if self._pool is None or not self._pool.entries:
            return p
        pooled = p * self.config["adversary_pool"]["share"]
        return (p - pooled) / (1.0 - pooled) if pooled < 1.0 else 1.0

    def adversarial_probability(self) -> float:
        """The adversarial share now (the curriculum's, when one is set)."""
        c = self._curriculum
        if not c:
            return self.config["adversarial_probability"]
        ramp = min(self._frames / c["ramp_frames"], 1.0) if c["ramp_frames"] > 0 else 1.0
        return c["start"] + ramp * (c["end"] - c["start"])

    def _draw_scenario(self, rng: np.random.Generator) -> str:
        if self._forced is not None:
            return self._forced["scenario"]  # draws nothing, as the scenario's own env does
        adversarial = rng.random() < self._unpooled_probability()
        names = list(self._weights)
        probs = np.array([self._weights[n] for n in names], dtype=np.float64)
        choice = names[int(rng.choice(len(names), p=probs / probs.sum()))]  # always drawn: stable RNG stream
        return choice if adversarial else "nominal"


def _check_curriculum(curriculum) -> dict | None:
    if curriculum is None:
        return None
    if not isinstance(curriculum, dict) or set(curriculum) != {"start", "end", "ramp_frames", "frames_done"}:
        raise ValueError("env config 'curriculum' must be a dict with start, end, ramp_frames, frames_done; "
                         f"got {curriculum!r}")
    for key in ("start", "end"):
        if not isinstance(curriculum[key], (int, float)) or not 0.0 <= curriculum[key] <= 1.0:
            raise ValueError(f"env config 'curriculum.{key}' = {curriculum[key]!r} is out of range [0, 1]")
    for key in ("ramp_frames", "frames_done"):
        if not isinstance(curriculum[key], int) or curriculum[key] < 0:
            raise ValueError(f"env config 'curriculum.{key}' = {curriculum[key]!r} must be an integer >= 0")
    return dict(curriculum)


ENV_CLASSES = {S.env_id(name): cls for name, cls in {
    "nominal": NominalEnv,
    "cut-in": CutInEnv,
    "sudden-brake": SuddenBrakeEnv,
    "tailgate": TailgateEnv,
    "blind-spot": BlindSpotEnv,
    "merge": MergeEnv,
    S.MIXTURE: AdversarialMixtureEnv,
}.items()}
