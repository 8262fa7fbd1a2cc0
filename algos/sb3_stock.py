"""SB3 DQN and PPO in highway-env's own environments, with highway-env's documented settings: the agents a
highway-env user trains instead of our planner.

``focalad-rl baseline-stock`` (focalad_rl/commands/baseline_stock.py) runs :func:`train_stock_agent`.

    focalad-rl baseline-stock --config configs/stock_dqn.yaml --set seed=1 --out runs/stock/dqn-s1
    focalad-rl baseline-stock --config configs/stock_ppo.yaml --set seed=1 --out runs/stock/ppo-s1

The env is the stock id as highway-env ships it (default ``highway-fast-v0``: ``Kinematics`` observation,
``DiscreteMetaAction``, 1 Hz decisions, its own reward, traffic and endings); nothing of ours changes it: SB3's
``Monitor`` wraps it, and our fast layer (``fast_simulation``, bit-identical episodes) speeds it up. The hyper-parameters default to highway-env's own SB3 scripts (``scripts/sb3_highway_dqn.py`` and
``scripts/sb3_highway_ppo.py``, 2 × 10^4 steps each; the values are in configs/stock_dqn.yaml and
configs/stock_ppo.yaml). One difference, a process layout only: their PPO script runs 6 envs in a
``SubprocVecEnv``, here they are a ``DummyVecEnv`` by default (same algorithm and rollouts; on 2 cores processes add
only pickling).

Writes into the run directory ``model.zip`` (SB3's save; its loader unpickles), the greedy network as
``stock_agent.safetensors`` + ``stock_agent.json`` (:func:`focalad_rl.evaluation.stock_agent.export_agent`:
what ``evaluate --baselines DIR`` loads, no pickle), ``logs/progress.csv`` and ``metrics.json`` (``{"baseline",
"algo", "env_id", "timesteps", "wall_s", "steps_per_s", "train": {last 100 episodes' mean return and length},
"model", "agent_spec", "config"}``). Training seeds: env ``i`` is seeded ``seed + i`` (inside the training range
0 … 99_999); evaluation plays held-out seeds through ``focalad-rl evaluate --closed-loop stock:<id>``.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import highway_env  # noqa: F401  (registers the stock ids; a spawned worker starts with an empty registry)
import numpy as np
import torch
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from focalad_rl.config import ConfigError, param
from focalad_rl.envs.stock import STOCK_CLASSES, make_native
from focalad_rl.evaluation.protocol import RESERVED_SEEDS
from focalad_rl.evaluation.stock_agent import ALGOS, export_agent
from focalad_rl.process_setup import resolve_device

MODEL_FILE = "model.zip"


@dataclass
class StockDQN:
    """DQN's settings (SB3 ``DQN`` arguments; defaults: highway-env's scripts/sb3_highway_dqn.py)."""

    net_arch: list[int] = param(default_factory=lambda: [256, 256], doc="Q-network hidden widths")  # noqa: RUF009
    learning_rate: float = param(5e-4, low=0.0, high=1.0, doc="Adam learning rate")
    buffer_size: int = param(15_000, low=1, doc="replay buffer, transitions")
    learning_starts: int = param(200, low=0, doc="steps of random play before the first update")
    batch_size: int = param(32, low=1, doc="replay minibatch")
    gamma: float = param(0.8, low=0.0, high=1.0, doc="discount per 1 s decision")
    train_freq: int = param(1, low=1, doc="env steps between updates")
    gradient_steps: int = param(1, low=1, doc="updates per train_freq")
    target_update_interval: int = param(50, low=1, doc="env steps between target-network copies")
    exploration_fraction: float = param(0.1, low=0.0, high=1.0, doc="share of total_steps over which ε decays "
                                                                    "(SB3's default; the script keeps it)")
    exploration_final_eps: float = param(0.05, low=0.0, high=1.0, doc="final ε (SB3's default)")


@dataclass
class StockPPO:
    """PPO's settings (SB3 ``PPO`` arguments; defaults: highway-env's scripts/sb3_highway_ppo.py)."""

    net_arch: list[int] = param(default_factory=lambda: [256, 256],  # noqa: RUF009
                                doc="hidden widths of the policy and of the value network (separate)")
    n_envs: int = param(6, low=1, high=64, doc="vectorised envs (the script's n_cpu)")
    n_steps: int = param(128, low=1, doc="rollout per env (the script's batch_size * 12 // n_cpu)")
    batch_size: int = param(64, low=1, doc="minibatch")
    n_epochs: int = param(10, low=1, high=100, doc="epochs per rollout")
    learning_rate: float = param(5e-4, low=0.0, high=1.0, doc="Adam learning rate")
    gamma: float = param(0.8, low=0.0, high=1.0, doc="discount per 1 s decision")
    vec_env: str = param("dummy", choices=("dummy", "subproc"), doc="DummyVecEnv or SubprocVecEnv (the script's)")


@dataclass
class StockAgentConfig:
    """Settings of ``focalad-rl baseline-stock`` (defaults: configs/stock_dqn.yaml, configs/stock_ppo.yaml)."""

    algo: str = param("dqn", choices=ALGOS, doc="dqn or ppo")
    env_id: str = param("highway-fast-v0", choices=tuple(STOCK_CLASSES), doc="the stock highway-env id trained in")
    total_steps: int = param(20_000, low=1, doc="env steps (1 Hz decisions) summed over envs")
    seed: int = param(0, low=0, doc="first training seed; env i gets seed + i")
    threads: int = param(1, low=1, high=256, doc="torch CPU threads")
    device: str = param("cpu", choices=("auto", "cpu", "cuda"), doc="networks and training")
    fast_simulation: bool = param(True, doc="our fast layer (bit-identical episodes, tests/test_fast_sim.py); "
                                            "false = highway-env's own code, the same numbers 3-10x slower")
    dqn: StockDQN = field(default_factory=StockDQN)
    ppo: StockPPO = field(default_factory=StockPPO)

    @property
    def n_envs(self) -> int:
        return self.ppo.n_envs if self.algo == "ppo" else 1

    def __post_init__(self) -> None:
        low, high = RESERVED_SEEDS["training"]
        if not (low <= self.seed and self.seed + self.n_envs <= high):
            raise ConfigError(f"baseline-stock: seed = {self.seed}: seeds {self.seed} … {self.seed + self.n_envs - 1}"
                              f" leave the training range {low} … {high - 1}")


@dataclass
class _EnvMaker:
    """Picklable stock env factory (SubprocVecEnv spawns)."""

    env_id: str
    fast_simulation: bool = True

    def __call__(self) -> gym.Env:
        # Monitor: episode returns and lengths for the training summary
        return Monitor(make_native(self.env_id, fast_simulation=self.fast_simulation))


def build_model(config: StockAgentConfig, device: torch.device):
    """The SB3 model with its envs (seeded ``seed + i``); ``model.get_env()`` holds the envs to close."""
    if config.algo == "dqn":
        d = config.dqn
        vec = DummyVecEnv([_EnvMaker(config.env_id, config.fast_simulation)])
        vec.seed(config.seed)
        return DQN("MlpPolicy", vec, policy_kwargs={"net_arch": list(d.net_arch)}, learning_rate=d.learning_rate,
                   buffer_size=d.buffer_size, learning_starts=d.learning_starts, batch_size=d.batch_size,
                   gamma=d.gamma, train_freq=d.train_freq, gradient_steps=d.gradient_steps,
                   target_update_interval=d.target_update_interval, exploration_fraction=d.exploration_fraction,
                   exploration_final_eps=d.exploration_final_eps, seed=config.seed, device=device, verbose=0)
    p = config.ppo
    makers = [_EnvMaker(config.env_id, config.fast_simulation) for _ in range(p.n_envs)]
    vec = DummyVecEnv(makers) if p.vec_env == "dummy" else SubprocVecEnv(makers, start_method="spawn")
    vec.seed(config.seed)
    arch = list(p.net_arch)
    return PPO("MlpPolicy", vec, policy_kwargs={"net_arch": {"pi": arch, "vf": arch}}, n_steps=p.n_steps,
               batch_size=p.batch_size, n_epochs=p.n_epochs, learning_rate=p.learning_rate, gamma=p.gamma,
               seed=config.seed, device=device, verbose=0)


def train_stock_agent(config: StockAgentConfig, out_dir: str | Path) -> dict[str, Any]:
    """Train the agent, save ``out_dir/model.zip`` and its safe export; returns the metrics (module docstring)."""
    torch.set_num_threads(config.threads)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    model = build_model(config, resolve_device(config.device))
    vec = model.get_env()
    try:
        model.set_logger(configure(str(out_dir / "logs"), ["csv"]))
        seen = vec.get_attr("config", indices=0)[0]  # the stock config the agent trains in
        env_config = {"observation": dict(seen["observation"]), "action": dict(seen["action"])}
        start = time.perf_counter()
        model.learn(total_timesteps=config.total_steps)
        wall = time.perf_counter() - start
        episodes = list(model.ep_info_buffer or [])  # the last 100 Monitor episodes
        model_path = out_dir / MODEL_FILE
        model.save(model_path)
        spec_path = export_agent(model, config.algo, out_dir, config.env_id, env_config, zip_path=model_path)
    finally:
        vec.close()
    return {"baseline": f"sb3-{config.algo}-stock", "algo": config.algo, "env_id": config.env_id,
            "timesteps": int(model.num_timesteps), "wall_s": round(wall, 2),
            "steps_per_s": round(model.num_timesteps / wall, 1) if wall > 0 else None,
            "train": {"episodes_in_buffer": len(episodes), "mean_return": _mean([e["r"] for e in episodes]),
                      "mean_length": _mean([e["l"] for e in episodes])},
            "model": str(model_path), "agent_spec": str(spec_path), "config": asdict(config)}


def _mean(values: list[float]) -> float | None:
    return round(float(np.mean(values)), 3) if values else None
