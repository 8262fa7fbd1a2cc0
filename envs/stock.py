"""highway-env's own environments (``highway-v0``, ``highway-fast-v0``, ``merge-v0``) behind our interface.

:func:`stock_class` derives, from a stock env class, a class that keeps the stock road, traffic, densities,
``_is_terminated`` / ``_is_truncated`` (collision, off-road, time limit; merge-v0's end of road) and config
(``default_config()`` of the stock class), and swaps only what the agent sees and does:

- observation: the scene of ``focalad_rl/scene.py`` built by :func:`~focalad_rl.envs.observation.build_scene`
  from a ground-truth log (:func:`~focalad_rl.envs.ground_truth.take_snapshot`) recorded on the stock road after
  every decision, after a ``warmup`` (s) in which the ego holds its speed and heading so the 4-frame history is
  full at the first decision; the episode clock (and so the stock time limit) starts after it;
- action: the 12 ego-frame waypoints at 2 Hz, executed by our tracker (``EgoVehicle`` + ``TrajectoryAction``);
  the ego's ``main_lanes`` are the stock road's main lanes (what the privileged experts may drive in: never a
  ramp, nor merge-v0's acceleration lane, which ends in an obstacle);
- timing: ``policy_frequency`` 2 Hz and ``simulation_frequency`` 10 Hz (the stock ids use 1 Hz / 15 Hz): the
  scene history and the plan are 0.5 s apart, which 15 Hz cannot step in whole frames. ``duration`` (s) is the
  stock id's, so an episode of ``highway-v0`` is 40 s = 80 decisions; merge-v0 has none (``None``: no time
  limit, its stock rule), and a set one truncates it as well (our action can stop the ego short of the end);
- endings: the stock ``_is_terminated``; a stock termination without a collision or leaving the road (merge-v0
  past x = 370 m) is the end of the road, ``info["end_of_road"]``, which our closed-loop record counts as
  completed;
- reward: ours (``envs/rewards.py``, weights under ``reward``); the stock reward is ``info["stock_reward"]`` and
  its terms ``info["stock_rewards"]``, computed as if the ego's action were the stock ``DiscreteMetaAction`` IDLE,
  or LANE_LEFT on a decision where the ego's lane changed (merge-v0 penalises lane changes by action).

Registered as ``focalad/stock-<stock id>`` (e.g. ``focalad/stock-highway-v0``; :data:`STOCK_IDS`); the
``stock:<stock id>`` spelling maps to it through :func:`stock_env_id`.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from highway_env.envs.highway_env import HighwayEnv, HighwayEnvFast
from highway_env.envs.merge_env import MergeEnv

from focalad_rl import scene as S
from focalad_rl.config import to_dict
from focalad_rl.constants import SPEED_LIMIT
from focalad_rl.envs import rewards, spaces
from focalad_rl.envs.actions import check_trajectory
from focalad_rl.envs.config import DetectionNoiseParams, RewardParams
from focalad_rl.envs.fast import FastSimulation, enable_fast_simulation
from focalad_rl.envs.ground_truth import LANE, EpisodeLog, append_snapshot, take_snapshot
from focalad_rl.envs.observation import MAP_AHEAD, MAP_BEHIND
from focalad_rl.envs.road import traffic_speed

#: stock id → stock env class
STOCK_CLASSES = {"highway-v0": HighwayEnv, "highway-fast-v0": HighwayEnvFast, "merge-v0": MergeEnv}
PREFIX = "stock:"
#: edges of the stock roads that carry the main lanes (lane column = lane id); any other edge is a ramp
MAIN_EDGES = {("0", "1"), ("a", "b"), ("b", "c"), ("c", "d")}
#: the stock DiscreteMetaAction indices the stock reward is computed with
LANE_LEFT, IDLE = 0, 1


def stock_env_id(name: str) -> str:
    """``stock:highway-v0`` or ``highway-v0`` → ``focalad/stock-highway-v0``; a one-line ``ValueError`` otherwise."""
    stock = name.removeprefix(PREFIX)
    if stock not in STOCK_CLASSES:
        raise ValueError(f"unknown stock highway-env id '{name}' (known: {', '.join(STOCK_CLASSES)})")
    return f"focalad/stock-{stock}"


def scenario_name(name: str) -> str:
    """The scenario name closed-loop records carry, ``highway-v0`` → ``stock-highway``: ``focalad_rl.scene.env_id``
    of it is the adapter's id."""
    return stock_env_id(name).removeprefix("focalad/").removesuffix("-v0")


def stock_scenario(name: str) -> str | None:
    """The scenario name of ``stock:highway-v0`` or ``stock-highway`` (``stock-highway``), None for any other
    name; an unknown ``stock:`` id raises the one-line ``ValueError`` of :func:`stock_env_id`."""
    if name.startswith(PREFIX):
        return scenario_name(name)
    known = {scenario_name(stock): stock for stock in STOCK_CLASSES}
    return name if name in known else None


def native_id(scenario: str) -> str:
    """The stock highway-env id a stock scenario name stands for, ``stock-highway`` → ``highway-v0``; a one-line
    ``ValueError`` for a name that is not a stock scenario."""
    known = {scenario_name(stock): stock for stock in STOCK_CLASSES}
    if scenario not in known:
        raise ValueError(f"scenario '{scenario}' is not one of highway-env's own envs ({', '.join(known)})")
    return known[scenario]


def make_native(stock: str, config: dict | None = None, fast_simulation: bool = True) -> gym.Env:
    """highway-env's own env ``stock`` (e.g. ``highway-v0``) as it ships, its config updated by ``config``:
    Kinematics observation, DiscreteMetaAction, its reward and endings (what SB3 agents of highway-env's users
    train in). ``fast_simulation``: our fast layer (:class:`~focalad_rl.envs.fast.FastSimulation`, bit-identical
    episodes). One-line ``ValueError`` for an id that is not one of :data:`STOCK_CLASSES`."""
    if stock not in STOCK_CLASSES:
        raise ValueError(f"unknown stock highway-env id '{stock}' (known: {', '.join(STOCK_CLASSES)})")
    env = gym.make(stock, config=dict(config or {}))
    return FastSimulation(env) if fast_simulation else env


#: every registered stock adapter id
STOCK_IDS = tuple(stock_env_id(name) for name in STOCK_CLASSES)


class StockAdapter:
    """Mixin put in front of a stock highway-env class (see :func:`stock_class`); ``STOCK_ID`` names the id."""

    STOCK_ID = ""

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update({
            "observation": {"type": "Scene"},
            "action": {"type": "Trajectory"},
            "policy_frequency": S.POLICY_FREQUENCY,
            "simulation_frequency": S.SIMULATION_FREQUENCY,
            "warmup": 1.5,  # s with the ego holding speed and heading before the first decision
            "reward": to_dict(RewardParams()),
            "detection_noise": to_dict(DetectionNoiseParams()),
            "speed_limit": SPEED_LIMIT,  # m/s: what closed-loop evaluation's route length reads (the roads' 30)
            "adversary": {},  # no adversary: closed-loop evaluation reads the key
            "difficulty": 0.0,  # unused: closed-loop evaluation sets it
            "fast_simulation": True,  # our fast layer on the stock road and vehicles: bit-identical episodes
        })
        config.setdefault("duration", None)  # s; merge-v0 has no time limit of its own
        return config

    def configure(self, config: dict | None) -> None:
        super().configure(config)
        frames = self.config["simulation_frequency"] / self.config["policy_frequency"]
        if self.config["policy_frequency"] != S.POLICY_FREQUENCY or frames != int(frames):
            raise ValueError(f"{self.STOCK_ID}: policy_frequency must be {S.POLICY_FREQUENCY} Hz (the scene "
                             f"history is 0.5 s apart) and simulation_frequency a multiple of it, got "
                             f"{self.config['policy_frequency']} / {self.config['simulation_frequency']}")
        if self.config.get("ego_driver", "policy") != "policy":  # the privileged expert needs our suite's road
            raise ValueError(f"{self.STOCK_ID}: ego_driver = {self.config['ego_driver']!r} is not supported "
                             "(only 'policy': the action drives the ego)")
        if not 0.0 <= self.config["warmup"] <= 10.0:
            raise ValueError(f"{self.STOCK_ID}: warmup = {self.config['warmup']!r} s is out of range [0, 10]")
        duration = self.config["duration"]
        if duration is not None and not (isinstance(duration, (int, float)) and duration > 0):
            raise ValueError(f"{self.STOCK_ID}: duration = {duration!r} must be a positive number of s or None")
        for key, ours in (("observation", spaces.SCENE), ("action", spaces.TRAJECTORY)):
            if self.config[key].get("type", ours) != ours:  # the log, the map lanes and the info read ours
                raise ValueError(f"{self.STOCK_ID}: {key} type {self.config[key]['type']!r} is not supported "
                                 f"(only {ours!r})")

    def define_spaces(self) -> None:
        spaces.define_spaces(self)

    # --- episode setup ------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._episode_seed = seed
        return super().reset(seed=seed, options=options)

    def _reset(self) -> None:
        self.ground_truth = None
        super()._reset()  # the stock road and traffic, the ego built as our EgoVehicle
        self.noise_rng = np.random.default_rng(int(self.np_random.integers(2**63 - 1)))
        self._next_id = 0
        ego = self.vehicle
        ego.simulation_frequency = self.config["simulation_frequency"]
        ego.role = "ego"
        ego.main_lanes = self._main_lanes()
        if self.config["fast_simulation"]:  # after the ego exists: it is converted with the traffic
            enable_fast_simulation(self.road)
        self.ground_truth = EpisodeLog(scenario=scenario_name(self.STOCK_ID), seed=getattr(self, "_episode_seed", None),
                                       adversary_id=-1, adversary_params={})
        self._warm_up()
        self._choose_map_lanes()

    def _warm_up(self) -> None:
        """``warmup`` s of the stock traffic with the ego holding speed and heading (no plan yet), one snapshot
        every 0.5 s; the clock restarts at 0 afterwards so the stock time limit counts decisions only."""
        frames = int(self.config["simulation_frequency"] // self.config["policy_frequency"])
        decisions = round(self.config["warmup"] * self.config["policy_frequency"])
        dt = 1.0 / self.config["simulation_frequency"]
        self._record(-decisions * S.POLICY_DT)
        for k in range(decisions):
            for _ in range(frames):
                self.road.act()
                self.road.step(dt)
            self._record(-(decisions - k - 1) * S.POLICY_DT)
        self.vehicle.reference = None
        self.time, self.steps = 0.0, 0
        self._start_x = float(self.vehicle.position[0])

    def _record(self, time: float) -> None:
        """One ground-truth snapshot, the ego first; stable ids for vehicles seen for the first time."""
        ego = self.vehicle
        vehicles = [ego, *(v for v in self.road.vehicles if v is not ego)]
        for v in vehicles:
            if getattr(v, "agent_id", None) is None or getattr(v, "_stock_env", None) is not self:
                v.agent_id, v._stock_env = self._next_id, self
                self._next_id += 1
        lanes_count = self._lanes_count()
        snap = take_snapshot(vehicles, time, lanes_count)
        # take_snapshot knows our road's main edge only: the stock roads name theirs differently
        snap.states[:, LANE] = [v.lane_index[2] if tuple(v.lane_index[:2]) in MAIN_EDGES and
                                v.lane_index[2] < lanes_count else lanes_count for v in vehicles]
        append_snapshot(self.ground_truth, snap)

    def _lanes_count(self) -> int:
        return int(self.config.get("lanes_count", 2))  # merge-v0's main road has 2 lanes and no such key

    def _main_lanes(self) -> list[tuple[str, str, int]]:
        """Every lane index of the main road's edges (:data:`MAIN_EDGES`, in network order), lane ids below the
        main lanes count: merge-v0's 2 lanes on each of its 3 edges, highway-v0's ``lanes_count`` on one."""
        count = self._lanes_count()
        return [(start, end, i) for start, to in self.road.network.graph.items() for end, lanes in to.items()
                if (start, end) in MAIN_EDGES for i in range(min(len(lanes), count))]

    # --- stepping -----------------------------------------------------------------------------------------
    def step(self, action):
        action = check_trajectory(action).reshape(-1)  # refuse bad input before anything moves
        self._lane_before = self.vehicle.lane_index
        return super().step(action)

    def _simulate(self, action=None) -> None:
        super()._simulate(action)
        self._record(self.time)
        self._choose_map_lanes()

    def _choose_map_lanes(self) -> None:
        """On a road of more than NUM_LANES lanes (merge-v0 has 9), show the map the NUM_LANES lanes that overlap
        the sampled stretch around the ego and lie laterally closest, in network order; the scene builder reads
        its lane list from the road's cache (``observation.road_lanes``), so setting that cache is the choice."""
        lanes = [lane for _, to_dict in self.road.network.graph.items() for _, lane_list in to_dict.items()
                 for lane in lane_list]
        if len(lanes) <= S.NUM_LANES:
            return
        xy = self.vehicle.position
        rank = []
        for m, lane in enumerate(lanes):
            s, r = lane.local_coordinates(xy)
            overlaps = s + MAP_AHEAD >= 0.0 and s - MAP_BEHIND <= lane.length
            rank.append((not overlaps, abs(r), m))
        keep = sorted(m for *_, m in sorted(rank)[: S.NUM_LANES])
        self.road._focalad_lanes = [lanes[m] for m in keep]

    def _stock_action(self) -> int:
        before = getattr(self, "_lane_before", None)
        return LANE_LEFT if before is not None and before[2] != self.vehicle.lane_index[2] else IDLE

    def _rewards(self, action) -> dict[str, float]:
        return super()._rewards(self._stock_action())

    def _reward(self, action) -> float:
        terms = rewards.reward_terms(self, self.config["reward"], 0.0)
        return rewards.total_reward(terms, self.config["reward"])

    def _is_truncated(self) -> bool:
        duration = self.config["duration"]  # None: no time limit (the stock one is not asked: highway's needs one)
        return duration is not None and bool(self.time >= duration - 1e-9 or super()._is_truncated())

    def _is_end_of_road(self) -> bool:
        """A stock termination that is neither a collision nor leaving the road: the end of a finite road
        (merge-v0: past x = 370 m, its merge behind the ego; highway-v0 has none)."""
        offroad_end = self.config.get("offroad_terminal", False) and not self.vehicle.on_road
        return bool(super()._is_terminated() and not self.vehicle.crashed and not offroad_end)

    def _info(self, obs, action=None) -> dict:
        info = super()._info(obs, self._stock_action())
        ego = self.vehicle
        info.update({
            "action": None if action is None else np.array(action, dtype=np.float32),
            "crashed": np.bool_(ego.crashed),
            "stock_reward": float(super()._reward(self._stock_action())),
            "stock_rewards": info.pop("rewards", {}),
            "scenario": self.ground_truth.scenario,
            "time": float(self.time),
            "distance": float(ego.position[0] - self._start_x),
            "traffic_speed": traffic_speed(self.road, ego),
            "on_road": bool(ego.on_road),
            "end_of_road": self._is_end_of_road(),
            "seed": self._episode_seed if getattr(self, "_episode_seed", None) is not None else -1,
            "agent_ids": self.observation_type.agent_ids.copy(),
        })
        return info


def stock_class(name: str) -> type:
    """The adapter class of stock id ``name`` (``highway-v0`` or ``stock:highway-v0``)."""
    stock_env_id(name)  # the one-line error for unknown ids
    stock = name.removeprefix(PREFIX)
    return _CLASSES[stock]


_CLASSES = {stock: type(f"Stock{base.__name__}", (StockAdapter, base), {"STOCK_ID": stock,
                                                                      "__module__": __name__})
            for stock, base in STOCK_CLASSES.items()}
for _stock, _cls in _CLASSES.items():
    globals()[_cls.__name__] = _cls  # importable by name: gymnasium's entry point and pickling need it
    if stock_env_id(_stock) not in gym.registry:
        gym.register(id=stock_env_id(_stock), entry_point=f"{__name__}:{_cls.__name__}")


def make_stock(name: str, config: dict | None = None, **kwargs) -> gym.Env:
    """``gym.make`` of the adapter of stock id ``name`` (``highway-v0``, ``stock:highway-v0`` or
    ``focalad/stock-highway-v0``) with config overrides (stock keys, ``warmup``, ``reward``, ...)."""
    env_id = name if name in STOCK_IDS else stock_env_id(name)
    return gym.make(env_id, config=config or {}, **kwargs)
