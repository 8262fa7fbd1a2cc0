"""``FocalADEnv``: the highway-env environment every suite scenario derives from.

One episode: build the road, place the ego and the scenario's adversaries, fill the traffic window, simulate a
1.5 s warm-up (so the 4-frame history is full at the first decision), then step at 2 Hz policy / 10 Hz
simulation. After every policy step the env records a ground-truth :class:`Snapshot`, logs collisions, and
moves the traffic window with the ego. The observation is the scene of ``focalad_rl/scene.py``; the action a
6-waypoint trajectory (``DiscreteMetaAction`` by config for baselines); the reward is in ``envs/rewards.py``.

An episode is reproducible from (scenario id, config, seed): every random draw comes from ``self.np_random``.
"""

from __future__ import annotations

import numpy as np
from highway_env.envs.common.abstract import AbstractEnv

from focalad_rl import scene as S
from focalad_rl.envs import adversaries, registry, rewards, spaces
from focalad_rl.envs.actions import TrajectoryAction, check_trajectory
from focalad_rl.envs.config import SECTIONS, check_config_type, check_env_config, default_env_config
from focalad_rl.envs.ego import EgoVehicle
from focalad_rl.envs.fast import enable_fast_simulation, fast_vehicle, velocity_xy
from focalad_rl.envs.ground_truth import SPEED, EpisodeLog, append_snapshot, stock_velocity_xy, take_snapshot
from focalad_rl.envs.observation import SceneObservation
from focalad_rl.envs.placement import EGO_START_X
from focalad_rl.envs.road import build_road, drop_far_vehicles, fill_window, main_lane, traffic_speed


class FocalADEnv(AbstractEnv):
    """Base class of the suite; a scenario's class (envs/scenarios/) sets ``SCENARIO``, its
    :class:`~focalad_rl.envs.registry.Scenario` (setup, adversary ranges)."""

    SCENARIO: registry.Scenario | None = None

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update(default_env_config())
        config.update({
            "observation": {"type": "Scene"},
            "action": {"type": "Trajectory"},
            "adversary": {},
            "curriculum": None,
            "screen_width": 800,
            "screen_height": 240,
            "scaling": 4.0,
            "centering_position": [0.35, 0.5],
        })
        return config

    def configure(self, config: dict | None) -> None:
        check_config_type(config)  # a list or a string would fail below with an AttributeError
        if config:
            for key in SECTIONS:
                if isinstance(config.get(key), dict):  # partial nested dicts keep the other defaults
                    config = {**config, key: {**self.config.get(key, {}), **config[key]}}
        super().configure(config)
        check_env_config(self.config)

    def define_spaces(self) -> None:
        spaces.define_spaces(self)

    # --- episode setup ------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._episode_seed = seed
        return super().reset(seed=seed, options=options)

    def _reset(self) -> None:
        rng = self.np_random
        self._next_id = 0
        self.ground_truth = None  # marks "initial placement": the fast layer is applied to the whole road after
        self.noise_rng = np.random.default_rng(int(rng.integers(2**63 - 1)))
        # its own stream from the seed, so turning lapses on leaves the traffic of an episode unchanged
        self.lapse_rng = np.random.default_rng([int(self._episode_seed or 0), 0x1A95E])
        self._lapse_end: float | None = None
        setup = self._draw_scenario(rng)
        scenario = setup.name
        params = {} if not setup.adversarial else adversaries.sample_params(
            setup, self.config["difficulty"], rng, self.config["adversary"].get(scenario, {})
            if _nested(self.config["adversary"]) else self.config["adversary"])
        self.scenario = scenario
        self.road = build_road(self.config["lanes_count"], self.config["speed_limit"], rng,
                               ramp=setup.ramp(self, params) if setup.ramp is not None else None)
        self.road.np_random = rng
        ego_lane = setup.ego_lane(self, rng)
        self.vehicle = self._make_ego(ego_lane)
        adversary, keep_clear = setup.place(self, params, rng)
        fill_window(self.road, self.vehicle, self.config["traffic_count"], self.config["lanes_count"],
                    self.config["window_ahead"], self.config["window_behind"], rng,
                    on_create=self._register, keep_clear=keep_clear)
        self.adversary = adversary
        self.ground_truth = EpisodeLog(scenario=scenario, seed=self._episode_seed,
                                       adversary_id=adversary.agent_id if adversary is not None else -1,
                                       adversary_params=params)
        if self.config["fast_simulation"]:
            enable_fast_simulation(self.road)
        self._warm_up()

    def _draw_scenario(self, rng: np.random.Generator) -> registry.Scenario:
        return self.SCENARIO

    def _make_ego(self, lane: int) -> EgoVehicle:
        lane_index = main_lane(lane)
        road_lane = self.road.network.get_lane(lane_index)
        if self.action_type is not None and not isinstance(self.action_type, TrajectoryAction):
            cls = self.action_type.vehicle_class  # e.g. MDPVehicle for DiscreteMetaAction baselines
        else:
            cls = EgoVehicle
        ego = cls(self.road, road_lane.position(EGO_START_X, 0.0), road_lane.heading_at(EGO_START_X),
                  self.config["ego_speed"])
        ego.target_speed = self.config["ego_speed"]
        if isinstance(ego, EgoVehicle):
            ego.main_lanes = [main_lane(i) for i in range(self.config["lanes_count"])]
            ego.simulation_frequency = self.config["simulation_frequency"]
        ego.role = "ego"
        self._register(ego)
        self.road.vehicles.insert(0, ego)
        return ego

    def _register(self, vehicle):
        """Give a vehicle its stable id (and the fast layer, when on)."""
        vehicle.agent_id = self._next_id
        self._next_id += 1
        if isinstance(vehicle, adversaries.ScriptedVehicle):
            vehicle._dt = 1.0 / self.config["simulation_frequency"]
        if self.config["fast_simulation"] and getattr(self, "ground_truth", None) is not None:
            vehicle = fast_vehicle(vehicle)
        return vehicle

    def add_scripted(self, cls, lane_index, x: float, speed: float, params: dict, role: str = "adversary"):
        """Place a scripted vehicle of ``cls`` centred on ``lane_index`` at world ``x``; returns it."""
        lane = self.road.network.get_lane(lane_index)
        s, _ = lane.local_coordinates(np.array([x, lane.position(0, 0)[1]]))
        vehicle = cls(self.road, lane.position(s, 0.0), lane.heading_at(s), speed, ego=self.vehicle,
                      params=params, clock=-self.config["warmup"])
        vehicle.target_speed = speed
        vehicle.role = role
        self._register(vehicle)
        self.road.vehicles.append(vehicle)
        return vehicle

    def _warm_up(self) -> None:
        """Simulate ``warmup`` seconds with the ego lane-keeping, recording the history frames."""
        ego = self.vehicle
        driver = self.config["ego_driver"]
        if isinstance(ego, EgoVehicle):
            ego.driver, ego.enable_lane_change = "expert", False
        frames = int(self.config["simulation_frequency"] // self.config["policy_frequency"])
        decisions = round(self.config["warmup"] * self.config["policy_frequency"])
        dt = 1.0 / self.config["simulation_frequency"]
        self._record(-decisions / self.config["policy_frequency"])
        for k in range(decisions):
            for _ in range(frames):
                self.road.act()
                self.road.step(dt)
            self._record(-(decisions - k - 1) / self.config["policy_frequency"])
        if isinstance(ego, EgoVehicle):
            ego.driver, ego.enable_lane_change = driver, True
            ego.reference = None
        self._start_x = float(ego.position[0])  # progress counts from the first decision, not the warm-up

    # --- stepping -----------------------------------------------------------------------------------------
    def step(self, action):
        if isinstance(self.action_type, TrajectoryAction) and self.config["ego_driver"] == "policy":
            action = check_trajectory(action).reshape(-1)  # refuse bad input before anything moves
        self._update_lapse()
        return super().step(action)

    def _update_lapse(self) -> None:
        """End a finished expert lapse and maybe start one (at a decision time; see ``envs.config.ExpertLapseParams``)."""
        spec, ego = self.config["expert_lapses"], self.vehicle
        if spec["rate"] <= 0 or self.config["ego_driver"] != "expert" or not isinstance(ego, EgoVehicle):
            return
        if self._lapse_end is not None and self.time >= self._lapse_end - 1e-9:
            ego.lapse_acceleration, self._lapse_end = None, None
        if self._lapse_end is None and self.lapse_rng.random() < spec["rate"] * S.POLICY_DT:
            steps = self.lapse_rng.integers(round(spec["min_duration"] / S.POLICY_DT),
                                            round(spec["max_duration"] / S.POLICY_DT) + 1)
            acceleration = float(self.lapse_rng.uniform(spec["min_acceleration"], spec["max_acceleration"]))
            self._lapse_end = float(self.time + steps * S.POLICY_DT)
            ego.lapse_acceleration = acceleration
            self.ground_truth.lapses.append({"start": float(self.time), "end": self._lapse_end,
                                             "acceleration": acceleration})

    def _simulate(self, action=None) -> None:
        super()._simulate(action)
        self._record(self.time)
        drop_far_vehicles(self.road, self.vehicle, self.config["window_ahead"], self.config["window_behind"])
        fill_window(self.road, self.vehicle, self.config["traffic_count"], self.config["lanes_count"],
                    self.config["window_ahead"], self.config["window_behind"], self.np_random, edge_only=True,
                    on_create=self._register)

    def _record(self, time: float) -> None:
        append_snapshot(self.ground_truth, take_snapshot(
            self.road.vehicles, time, self.config["lanes_count"],
            velocity_xy if self.config["fast_simulation"] else stock_velocity_xy))

    # --- rewards, termination, info -----------------------------------------------------------------------
    def _jerk(self) -> float:
        snaps = self.ground_truth.snapshots
        if len(snaps) < 3:
            return 0.0
        v = [s.states[0, SPEED] for s in snaps[-3:]]
        a1, a2 = (v[1] - v[0]) / S.POLICY_DT, (v[2] - v[1]) / S.POLICY_DT
        return (a2 - a1) / S.POLICY_DT

    def _rewards(self, action) -> dict[str, float]:
        return rewards.reward_terms(self, self.config["reward"], self._jerk())

    def _reward(self, action) -> float:
        return rewards.total_reward(self._rewards(action), self.config["reward"])

    def _is_terminated(self) -> bool:
        return bool(self.vehicle.crashed or (self.config["offroad_terminal"] and not self.vehicle.on_road))

    def _is_truncated(self) -> bool:
        return bool(self.time >= self.config["duration"] - 1e-9)

    def _is_end_of_road(self) -> bool:
        """Whether the episode ended at the end of a finite road (``info["end_of_road"]``): never here, the
        traffic window moves with the ego along a road without end."""
        return False

    def _info(self, obs, action=None) -> dict:
        info = super()._info(obs, action)
        if isinstance(info.get("action"), np.ndarray):
            info["action"] = info["action"].copy()  # a caller reusing one action buffer must not alias infos
        ego = self.vehicle
        info.update({
            "crashed": np.bool_(ego.crashed),  # a numpy scalar, so torchrl's info reader can store it
            "scenario": self.scenario,
            "scenario_index": registry.SCENARIOS.index(self.scenario),
            "adversary": {"id": self.ground_truth.adversary_id, **self.ground_truth.adversary_params},
            "time": float(self.time),
            "distance": float(ego.position[0] - self._start_x),  # m along the road since the first decision
            "traffic_speed": traffic_speed(self.road, ego),
            "on_road": bool(ego.on_road),
            "end_of_road": self._is_end_of_road(),
            "seed": self._episode_seed if self._episode_seed is not None else -1,
        })
        if isinstance(self.observation_type, SceneObservation):
            info["agent_ids"] = self.observation_type.agent_ids.copy()  # stable id per agent slot, -1 empty
        return info


def _nested(adversary_config: dict) -> bool:
    """``config["adversary"]`` may map scenario → params (for the mixture) or be one scenario's params."""
    return any(isinstance(v, dict) for v in adversary_config.values())


