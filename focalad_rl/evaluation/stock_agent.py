"""Agents trained in highway-env's own environments the way highway-env's users train them, played there natively.

An SB3 DQN or PPO agent of ``focalad-rl baseline-stock`` (:mod:`focalad_rl.algos.sb3_stock`) observes highway-env's
``Kinematics`` observation ([5, 5]: presence, x, y, vx, vy of the ego and the 4 nearest vehicles, normalised,
relative to the ego) and picks one of the 5 ``DiscreteMetaAction`` indices (lane left, idle, lane right, faster,
slower) at the stock policy frequency (1 Hz). It reads no scene and emits no trajectory, so it cannot drive our
adapter (``envs/stock.py``); :func:`play_native_episode` plays a closed-loop job in the stock env itself
(:func:`focalad_rl.envs.stock.make_native`: ``gym.make("highway-v0")`` with our bit-identical fast layer, the stock
config untouched but for ``duration``, the protocol's episode length) on the job's seed, and measures it into the same :class:`~focalad_rl.metrics.episode_metrics.EpisodeRecord` as
:func:`focalad_rl.evaluation.closed_loop.play_episode` does, so its rows sit in the same tables.

What differs from the adapter's episode of the same seed (docs/stock_envs.md): the stock timing (1 Hz decisions,
the stock simulation frequency: 15 Hz, ``highway-fast-v0`` 5 Hz) where the adapter decides at 2 Hz and simulates
at 10 Hz, and no 1.5 s warm-up before the first decision. The seed draws the same initial traffic; its future
differs. The record's ``reward`` is ``None`` (our reward is a function of our scene); ``stock_reward`` is the sum
of the stock env's step rewards; ``comfort_fraction`` reads the ego's 1 Hz trajectory (dt = 1 s).

Loading never unpickles: ``baseline-stock`` writes the greedy network (DQN's Q-network, PPO's policy network and
action head) as ``stock_agent.safetensors`` + ``stock_agent.json`` beside SB3's ``model.zip``.
"""

from __future__ import annotations

import itertools
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import highway_env  # noqa: F401  (registers the stock ids in a spawned worker)
import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from focalad_rl.constants import SPEED_LIMIT
from focalad_rl.data.shards import sha256_file
from focalad_rl.envs.road import traffic_speed
from focalad_rl.envs.stock import make_native, native_id
from focalad_rl.metrics.comfort import comfort_fraction
from focalad_rl.metrics.episode_metrics import (
    COMPLETING_ENDINGS,
    EpisodeRecord,
    count_lane_changes,
    episode_ending,
)

ALGOS = ("dqn", "ppo")
#: activations a spec may name (looked up in torch.nn; nothing else is ever resolved from the file)
ACTIVATIONS = ("ReLU", "Tanh")
SPEC_FILE = "stock_agent.json"
WEIGHTS_FILE = "stock_agent.safetensors"
FORMAT = 1
KIND = "sb3-stock-agent"


def greedy_layers(model, algo: str) -> tuple[list[torch.nn.Linear], str]:
    """The Linear layers, in order, of the network whose argmax is ``model``'s deterministic action, and the
    activation between them: DQN's ``q_net.q_net`` (Q-values), PPO's ``mlp_extractor.policy_net`` then
    ``action_net`` (logits; the mode of a categorical is its argmax). ValueError for anything else."""
    if algo == "dqn":
        modules = list(model.q_net.q_net)
    elif algo == "ppo":
        modules = [*model.policy.mlp_extractor.policy_net, model.policy.action_net]
    else:
        raise ValueError(f"stock agent algo {algo!r} is not one of {list(ALGOS)}")
    layers = [m for m in modules if isinstance(m, torch.nn.Linear)]
    acts = {type(m).__name__ for m in modules if not isinstance(m, torch.nn.Linear)}
    if len(acts) != 1 or not acts <= set(ACTIVATIONS) or len(modules) != 2 * len(layers) - 1:
        raise ValueError(f"stock agent export: expected Linear layers with one activation of {list(ACTIVATIONS)} "
                         f"between them, got {[type(m).__name__ for m in modules]}")
    return layers, acts.pop()


def export_agent(model, algo: str, directory: str | Path, env_id: str, env_config: dict[str, Any],
                 zip_path: str | Path | None = None) -> Path:
    """Write ``model``'s greedy network as ``stock_agent.safetensors`` + ``stock_agent.json`` into ``directory``:
    the spec records the algo, the stock id it trained in, the observation and action config it saw
    (``env_config``: ``{"observation": ..., "action": ...}``), the layer widths and the zip's sha256."""
    layers, activation = greedy_layers(model, algo)
    directory = Path(directory)
    tensors = {}
    for i, layer in enumerate(layers):
        tensors[f"layers.{i}.weight"] = layer.weight.detach().cpu().contiguous()
        tensors[f"layers.{i}.bias"] = layer.bias.detach().cpu().contiguous()
    save_file(tensors, str(directory / WEIGHTS_FILE))
    spec = {"format": FORMAT, "kind": KIND, "algo": algo, "env_id": env_id, "env_config": env_config,
            "observation_shape": list(model.observation_space.shape), "n_actions": int(model.action_space.n),
            "widths": [int(layer.out_features) for layer in layers[:-1]], "activation": activation}
    if zip_path is not None:
        spec["zip_sha256"] = sha256_file(Path(zip_path))
    path = directory / SPEC_FILE
    path.write_text(json.dumps(spec, indent=2, sort_keys=True) + "\n")
    return path


class StockAgentPolicy:
    """An agent of ``focalad-rl baseline-stock``, greedy, playing highway-env's stock envs natively.

    ``native_stock`` tells the closed-loop evaluator to hand it the job (:func:`play_native_episode`) instead of
    our adapter's env. ``path``: the run directory or its ``stock_agent.json``; ``name``: the row label (default
    ``sb3-<algo>-stock``)."""

    native_stock = True

    def __init__(self, path: str | Path, name: str | None = None, device: str = "cpu"):
        path = Path(path)
        directory = path.parent if path.name == SPEC_FILE else path
        if not (directory / SPEC_FILE).is_file():
            raise ValueError(f"{directory / SPEC_FILE}: stock agent spec not found")
        self.path = str(directory)
        self.spec = self._read_spec(directory / SPEC_FILE)
        self.name = name or f"sb3-{self.spec['algo']}-stock"
        self.env_config: dict[str, Any] = {}  # our adapter's keys: none (it never plays the adapter)
        self.device = device
        self._net: torch.nn.Sequential | None = None

    @classmethod
    def handles(cls, path: Path) -> bool:
        """Whether ``path`` is a stock agent: its spec file, or a directory holding one."""
        return (path.name == SPEC_FILE and path.is_file()) or (path / SPEC_FILE).is_file()

    @staticmethod
    def _read_spec(path: Path) -> dict[str, Any]:
        try:
            spec = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise ValueError(f"{path}: unreadable stock agent spec ({type(err).__name__})") from None
        if not isinstance(spec, dict) or spec.get("kind") != KIND or spec.get("format") != FORMAT:
            raise ValueError(f"{path}: not a stock agent spec (expected kind {KIND!r}, format {FORMAT})")
        problems = [key for key, ok in (
            ("algo", spec.get("algo") in ALGOS), ("activation", spec.get("activation") in ACTIVATIONS),
            ("observation_shape", isinstance(spec.get("observation_shape"), list)
             and all(isinstance(d, int) and 0 < d <= 4096 for d in spec["observation_shape"])),
            ("n_actions", isinstance(spec.get("n_actions"), int) and 0 < spec["n_actions"] <= 64),
            ("widths", isinstance(spec.get("widths"), list)
             and all(isinstance(w, int) and not isinstance(w, bool) and 0 < w <= 65536 for w in spec["widths"])),
            ("env_config", isinstance(spec.get("env_config"), dict))) if not ok]
        if problems:
            raise ValueError(f"{path}: bad stock agent spec key '{problems[0]}' = {spec.get(problems[0])!r}")
        return spec

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_net": None}

    @property
    def net(self) -> torch.nn.Sequential:
        """Flatten → Linear/activation … → Linear: [B, *observation_shape] → [B, n_actions] scores."""
        if self._net is None:
            spec = self.spec
            sizes = [int(np.prod(spec["observation_shape"])), *spec["widths"], spec["n_actions"]]
            act = getattr(torch.nn, spec["activation"])
            modules: list[torch.nn.Module] = [torch.nn.Flatten()]
            for i, (a, b) in enumerate(itertools.pairwise(sizes)):
                modules += [torch.nn.Linear(a, b)] + ([act()] if i < len(sizes) - 2 else [])
            net = torch.nn.Sequential(*modules)
            weights = Path(self.path) / WEIGHTS_FILE
            try:
                tensors = load_file(str(weights))
            except (SafetensorError, OSError, ValueError) as err:
                raise ValueError(f"{weights}: unreadable safetensors file ({err})") from None
            linears = [m for m in net if isinstance(m, torch.nn.Linear)]
            expected = {f"layers.{i}.{k}": getattr(m, k).shape for i, m in enumerate(linears) for k in ("weight", "bias")}
            for key, shape in expected.items():
                if key not in tensors or tensors[key].shape != shape:
                    got = list(tensors[key].shape) if key in tensors else "missing"
                    raise ValueError(f"{weights}: '{key}' is {got}, {Path(self.path) / SPEC_FILE} implies {list(shape)}")
            if set(tensors) != set(expected):
                raise ValueError(f"{weights}: unexpected tensor '{min(set(tensors) - set(expected))}'")
            with torch.no_grad():
                for i, m in enumerate(linears):
                    m.weight.copy_(tensors[f"layers.{i}.weight"])
                    m.bias.copy_(tensors[f"layers.{i}.bias"])
            self._net = net.eval()
        return self._net

    def act(self, obs: np.ndarray) -> int:
        """The greedy ``DiscreteMetaAction`` index for one stock observation (``observation_shape``)."""
        with torch.no_grad():
            scores = self.net(torch.as_tensor(np.asarray(obs, dtype=np.float32))[None])
        return int(scores.argmax(-1).item())


_NATIVE_ENVS: dict[tuple, gym.Env] = {}  # per process: (stock id, config) → env


def _native_env(stock: str, config: dict[str, Any]) -> gym.Env:
    key = (stock, json.dumps(config, sort_keys=True))
    if key not in _NATIVE_ENVS:
        _NATIVE_ENVS[key] = make_native(stock, config)  # the fast layer: the same episodes, 3-10x faster
    return _NATIVE_ENVS[key]


def play_native_episode(policy: StockAgentPolicy, job) -> EpisodeRecord:
    """Play closed-loop ``job`` (an :class:`~focalad_rl.evaluation.closed_loop.EpisodeJob` of a stock scenario)
    in the stock env itself with ``policy``, ``job.duration`` s long (the stock ``duration``, and a time limit on
    ``merge-v0``, which has none), and measure it (the module docstring)."""
    if job.adversary or job.env or job.shift:
        raise ValueError(f"{policy.name} plays highway-env's own env as it is: no adversary, env section or shift "
                         f"(job {job.scenario} seed {job.seed})")
    stock = native_id(job.scenario)
    env = _native_env(stock, {**policy.spec["env_config"], "duration": job.duration})
    start = time.perf_counter()
    obs, _ = env.reset(seed=job.seed)
    base = env.unwrapped
    ego = base.vehicle
    dt = 1.0 / base.config["policy_frequency"]
    trajectory = [(ego.position[0], ego.position[1], ego.heading)]
    lanes = [ego.lane_index[2]]
    speeds, traffic, stock_rewards = [], [], []
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, _ = env.step(policy.act(obs))
        truncated = truncated or base.time >= job.duration - 1e-9  # merge-v0 has no time limit of its own
        speeds.append(float(ego.speed))
        traffic.append(traffic_speed(base.road, ego))
        stock_rewards.append(float(reward))
        trajectory.append((ego.position[0], ego.position[1], ego.heading))
        lanes.append(ego.lane_index[2])
    # a stock termination on the road without a collision can only be merge-v0's end past the merge
    ending = episode_ending(terminated, bool(ego.crashed), bool(ego.on_road), end_of_road=bool(ego.on_road))
    path = np.asarray(trajectory)  # [T + 1, 3] world x, y, heading at each decision
    return EpisodeRecord(
        scenario=job.scenario, seed=job.seed, episode=job.episode, collided=bool(ego.crashed),
        off_road=not bool(ego.on_road), completed=ending in COMPLETING_ENDINGS, ending=ending, reward=None,
        stock_reward=float(np.sum(stock_rewards)), progress_m=float(path[-1, 0] - path[0, 0]),
        route_m=float(SPEED_LIMIT * job.duration), mean_speed=float(np.mean(speeds)),
        traffic_speed=float(np.mean(traffic)), comfort_fraction=float(comfort_fraction(path, dt)),
        extra={"steps": len(speeds), "time_s": float(base.time), "wall_s": time.perf_counter() - start,
               "lane_changes": count_lane_changes(lanes), "native": stock})
