"""Stable-baselines3 PPO from scratch on the adversarial mixture (the RL baseline).

``focalad-rl baseline-sb3`` (focalad_rl/commands/baseline_sb3.py) runs :func:`train_sb3_baseline`.

    focalad-rl baseline-sb3 --config configs/sb3_baseline.yaml --set variant=discrete --out runs/sb3/discrete

With ``bc_data`` set (trajectory variant only), the policy is first fit to the expert's plans on a dataset split
by behaviour cloning (algos/sb3_bc.py) and PPO starts from the clone (configs/sb3_bc.yaml); ``total_steps=0``
then keeps the clone alone. A ``curriculum`` ramps the mixture's adversarial share as fine-tuning's does.

Two variants, both ``MlpPolicy`` on the flattened scene (:class:`focalad_rl.envs.wrappers.FlattenScene`):

* "trajectory": the 12-float waypoint action, normalised to [-1, 1] by :class:`NormalisedTrajectory` so SB3's
  unit Gaussian explores around a plausible plan (straight ahead at 20 m/s) instead of the env's whole box;
* "discrete": highway-env's ``DiscreteMetaAction`` (5 meta-actions: lane left, idle, lane right, faster, slower).

Writes into the run directory ``model.zip`` (``PPO.save``), the same policy as ``sb3_policy.safetensors`` +
``sb3_policy.json`` (spaces, net_arch, activation, variant, the zip's sha256), ``logs/progress.csv`` (SB3's
logger) and ``metrics.json`` (``{"baseline", "variant", "env_id", "timesteps", "wall_s", "steps_per_s",
"train": {...}, "bc": clone_expert(...) or absent, "model", "policy_spec", "closed_loop": compare_closed_loop(...)
or absent}``). Evaluation (:class:`focalad_rl.evaluation.policies.SB3Policy`) rebuilds the policy from the
safetensors + JSON pair, so nothing is unpickled; ``model.zip`` is kept for SB3's own tools (``PPO.load``
unpickles it: trust it only because you made it). Training seeds: the vectorised envs are seeded
``seed … seed + n_envs - 1`` (inside the training range 0 … 99_999); later episodes continue each env's
random stream.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import highway_env  # noqa: F401  (a spawned SubprocVecEnv worker starts with an empty registry)
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

import focalad_rl.envs as suite
from focalad_rl.algos.finetune_env import curriculum_slice
from focalad_rl.algos.ppo_config import CurriculumConfig
from focalad_rl.algos.sb3_bc import clone_expert, load_expert_pairs
from focalad_rl.config import ConfigError, param
from focalad_rl.envs import SUITE_IDS
from focalad_rl.envs.config import check_env_section
from focalad_rl.envs.wrappers import (
    FlattenScene,
    NormalisedTrajectory,
    normalised_to_waypoints,  # noqa: F401  (re-exported: the mapping lives there)
)
from focalad_rl.evaluation.closed_loop import ClosedLoopConfig, compare_closed_loop
from focalad_rl.evaluation.policies import SB3Policy
from focalad_rl.process_setup import resolve_device

VARIANTS = ("trajectory", "discrete")
#: env keys the baseline's own fields set (the variant sets the action)
SB3_ENV_KEYS = ("difficulty", "duration", "fast_simulation", "action", "curriculum")
MODEL_FILE = "model.zip"
TRAINING_SEEDS = (0, 100_000)  # the project's training seed range, [low, high)

@dataclass
class SB3BaselineConfig:
    """Settings of the SB3 PPO baseline (defaults: configs/sb3_baseline.yaml)."""

    variant: str = param("trajectory", choices=VARIANTS, doc="trajectory (12 floats) or discrete (meta-actions)")
    env_id: str = param("focalad/adversarial-v0", choices=SUITE_IDS, doc="training scenario (mixture by default)")
    difficulty: float = param(0.5, low=0.0, high=1.0, doc="adversary difficulty while training")
    duration: float = param(15.0, low=1.0, high=300.0, doc="s per training episode")
    env: dict[str, Any] = param(default_factory=dict,  # noqa: RUF009
                                doc="further env config of the training envs (envs/config.py: reward weights, "
                                    "scenario_weights, …), as finetune's env section")
    curriculum: CurriculumConfig | None = param(None,  # noqa: RUF009  (None: immutable)
                                                doc="adversarial share of the mixture over total_steps, as "
                                                    "finetune's ppo.curriculum (start, end, ramp_fraction); "
                                                    "null = the env's fixed share")
    total_steps: int = param(100_000, low=0, doc="env steps (decisions, 0.5 s each) summed over envs; 0 = no PPO "
                                                 "(with bc_data: the cloned policy alone)")
    n_envs: int = param(4, low=1, high=64, doc="vectorised envs")
    fast_simulation: bool = param(True, doc="our exact fast layer; false = stock highway-env code")
    vec_env: str = param("dummy", choices=("dummy", "subproc"), doc="DummyVecEnv (fine on 2 cores) or SubprocVecEnv")
    seed: int = param(0, low=0, high=99_999, doc="first training seed; envs get seed … seed + n_envs - 1")
    n_steps: int = param(256, low=1, doc="PPO rollout length per env")
    batch_size: int = param(64, low=1, doc="PPO minibatch size")
    n_epochs: int = param(10, low=1, high=100, doc="PPO epochs per rollout")
    learning_rate: float = param(3e-4, low=0.0, high=1.0, doc="Adam learning rate")
    gamma: float = param(0.99, low=0.0, high=1.0, doc="discount per 0.5 s decision")
    gae_lambda: float = param(0.95, low=0.0, high=1.0, doc="GAE lambda")
    clip_range: float = param(0.2, low=0.0, high=1.0, doc="PPO ratio clip")
    ent_coef: float = param(0.0, low=0.0, high=1.0, doc="entropy bonus")
    threads: int = param(1, low=1, high=256, doc="torch CPU threads")
    device: str = param("cpu", choices=("auto", "cpu", "cuda"),
                        doc="PPO networks, training and evaluation (SB3's MLPs are fastest on cpu)")
    bc_data: str | None = param(None, doc="dataset (focalad-rl collect) of the behaviour-cloning warm start; "
                                          "null = PPO from a random policy")
    bc_train_split: str = param("nominal-train", doc="split the clone is fit on")
    bc_val_split: str | None = param("nominal-val", doc="split scored after every BC epoch (null = none)")
    bc_epochs: int = param(20, low=1, high=10_000, doc="passes over the train split")
    bc_batch_size: int = param(256, low=1, high=65_536, doc="samples per BC step")
    bc_lr: float = param(1e-3, low=0.0, high=1.0, doc="Adam learning rate of the BC fit")
    bc_log_std: float | None = param(None, low=-20.0, high=2.0,
                                     doc="log σ of every action dim after BC (null = per dim, log of the clone's "
                                         "residual RMS on the train split: the max-likelihood σ of its mean)")
    evaluate: bool = param(True, doc="score the trained model with the closed-loop protocol at the end")
    closed_loop: ClosedLoopConfig = field(default_factory=lambda: ClosedLoopConfig(episodes_per_scenario=10))

    def __post_init__(self) -> None:
        # the env layer's validator (ConfigError): a typo fails before any model loads or episode runs
        check_env_section(self.env, SB3_ENV_KEYS, "baseline-sb3")
        if self.bc_data is not None and self.variant != "trajectory":
            raise ConfigError(f"baseline-sb3: bc_data needs variant=trajectory, got variant={self.variant}: the "
                              "dataset's targets are waypoint plans, not meta-actions, so there is nothing to clone")
        if self.total_steps == 0 and self.bc_data is None:
            raise ConfigError("baseline-sb3: total_steps=0 trains nothing without bc_data")


@dataclass
class EnvMaker:
    """Picklable env factory (SubprocVecEnv spawns): the suite env, flattened, with the variant's action."""

    env_id: str
    variant: str
    difficulty: float
    duration: float
    fast_simulation: bool = True
    env: dict[str, Any] = field(default_factory=dict)  # further env config (the config's env section)

    def __call__(self) -> gym.Env:
        config: dict[str, Any] = {**self.env, "difficulty": self.difficulty, "duration": self.duration,
                                  "fast_simulation": self.fast_simulation}
        if self.variant == "discrete":
            config["action"] = {"type": "DiscreteMetaAction"}
        env = FlattenScene(suite.make(self.env_id, config=config))
        if self.variant == "trajectory":
            env = NormalisedTrajectory(env)
        return Monitor(env)  # episode returns/lengths for the training summary


def make_vec_env(config: SB3BaselineConfig):
    """The vectorised training envs, seeded ``config.seed + i``."""
    env = dict(config.env)
    if config.curriculum is not None:  # each env ramps over its own share of the steps, as in fine-tuning
        env["curriculum"] = curriculum_slice(asdict(config.curriculum), config.n_envs, 0, config.total_steps)
    makers = [EnvMaker(config.env_id, config.variant, config.difficulty, config.duration, config.fast_simulation,
                       dict(env)) for _ in range(config.n_envs)]
    vec = DummyVecEnv(makers) if config.vec_env == "dummy" else SubprocVecEnv(makers, start_method="spawn")
    vec.seed(config.seed)
    return vec


def train_sb3_baseline(config: SB3BaselineConfig, out_dir: str | Path) -> dict[str, Any]:
    """Train PPO (from scratch, or from the behaviour clone of ``config.bc_data``), save ``out_dir/model.zip``
    and its safe export (``sb3_policy.*``), optionally score it closed loop; returns the metrics."""
    device = resolve_device(config.device)
    if config.seed + config.n_envs > TRAINING_SEEDS[1]:
        raise ConfigError(f"sb3 baseline: seeds {config.seed} … {config.seed + config.n_envs - 1} leave the "
                          f"training range {TRAINING_SEEDS[0]} … {TRAINING_SEEDS[1] - 1}")
    torch.set_num_threads(config.threads)
    bc_pairs = None
    if config.bc_data is not None:  # read before any env is built: a bad dataset fails at once
        bc_pairs = (load_expert_pairs(config.bc_data, config.bc_train_split),
                    load_expert_pairs(config.bc_data, config.bc_val_split) if config.bc_val_split else None)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    vec = make_vec_env(config)
    bc = None
    try:
        model = PPO("MlpPolicy", vec, n_steps=config.n_steps, batch_size=min(config.batch_size,
                                                                             config.n_steps * config.n_envs),
                    n_epochs=config.n_epochs, learning_rate=config.learning_rate, gamma=config.gamma,
                    gae_lambda=config.gae_lambda, clip_range=config.clip_range, ent_coef=config.ent_coef,
                    seed=config.seed, device=device, verbose=0)
        model.set_logger(configure(str(out_dir / "logs"), ["csv"]))
        if bc_pairs is not None:
            bc = clone_expert(model.policy, *bc_pairs, epochs=config.bc_epochs, batch_size=config.bc_batch_size,
                              lr=config.bc_lr, seed=config.seed, log_std=config.bc_log_std)
        start = time.perf_counter()
        if config.total_steps > 0:
            model.learn(total_timesteps=config.total_steps)
        wall = time.perf_counter() - start
        episodes = list(model.ep_info_buffer or [])  # the last 100 Monitor episodes (None before learn)
        model_path = out_dir / MODEL_FILE
        model.save(model_path)
        spec_path = SB3Policy.export(model, out_dir, config.variant, zip_path=model_path)  # loads without pickle
    finally:
        vec.close()
    metrics: dict[str, Any] = {
        "baseline": "sb3-ppo", "variant": config.variant, "env_id": config.env_id,
        "timesteps": int(model.num_timesteps), "wall_s": round(wall, 2),
        "steps_per_s": round(model.num_timesteps / wall, 1) if wall > 0 and model.num_timesteps else None,
        "train": {"episodes_in_buffer": len(episodes),
                  "mean_return": _mean([e["r"] for e in episodes]),
                  "mean_length": _mean([e["l"] for e in episodes])},
        **({"bc": bc} if bc is not None else {}),
        "model": str(model_path), "policy_spec": str(spec_path), "config": asdict(config),
    }
    if config.evaluate:
        e = config.closed_loop
        metrics["closed_loop"] = compare_closed_loop(
            [SB3Policy(out_dir, config.variant, device=config.device)],
            episodes_per_scenario=e.episodes_per_scenario, seed_base=e.seed_base, difficulty=e.difficulty,
            duration=e.duration, workers=e.workers)
    return metrics


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None  # None, not nan: metrics.json stays strict JSON


