"""The fine-tuning environment: the suite's mixture env as torchrl sees it during PPO.

``GymWrapper`` (reading ``crashed`` from info) → ``PlanModeAction`` (the 13-entry action: waypoints + plan mode;
only the waypoints reach the simulator) → ``RewardSum`` (episode return in ``episode_reward``). ``num_envs``
copies, each with its share of the curriculum: the adversarial probability ramps over ``ramp_frames / num_envs``
of its own steps, so the schedule is the same whichever process steps the copy. A collector worker (or the
single process) runs its copies in a ``SerialEnv`` built by :class:`BatchedEnvFactory`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import highway_env  # noqa: F401  (spawned workers start with an empty registry)
from torchrl.envs import GymWrapper, RewardSum, SerialEnv, TransformedEnv
from torchrl.envs.gym_like import default_info_dict_reader

import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids)
from focalad_rl.algos.action_transform import PlanModeAction


@dataclass(eq=False)  # hashable by identity: torchrl puts the factories in a set
class FinetuneEnvFactory:
    """Picklable factory of one transformed env (spawned workers import everything inside ``__call__``)."""

    env_id: str
    config: dict[str, Any] = field(default_factory=dict)
    plan_modes: int = 6

    def __call__(self):
        base = GymWrapper(gym.make(self.env_id, config=dict(self.config)))
        base.set_info_dict_reader(default_info_dict_reader(["crashed"]))
        return TransformedEnv(base, PlanModeAction(self.plan_modes)).append_transform(RewardSum())


@dataclass(eq=False)
class BatchedEnvFactory:
    """Picklable factory of a seeded ``SerialEnv`` over ``factories``: batch size [len(factories)]."""

    factories: list[FinetuneEnvFactory]
    seed: int

    def __call__(self):
        env = SerialEnv(len(self.factories), list(self.factories))
        env.set_seed(self.seed)
        return env


def env_factories(env_id: str, env_config: dict, num_envs: int, plan_modes: int, curriculum: dict | None,
                  frames_done: int, total_frames: int) -> list[FinetuneEnvFactory]:
    """One factory per fine-tuning env, each carrying its own slice of the curriculum.

    Args:
        curriculum: {"start", "end", "ramp_fraction"} of the whole run, or None for a fixed mixture.
        frames_done: frames already collected (a resumed run continues the schedule).
    """
    factories = []
    for _ in range(num_envs):
        config = dict(env_config)
        if curriculum is not None:
            config["curriculum"] = {
                "start": float(curriculum["start"]), "end": float(curriculum["end"]),
                "ramp_frames": int(curriculum["ramp_fraction"] * total_frames) // num_envs,
                "frames_done": frames_done // num_envs}
        factories.append(FinetuneEnvFactory(env_id, config, plan_modes))
    return factories


def split_among_workers(factories: list[FinetuneEnvFactory], num_workers: int, seed: int
                        ) -> list[BatchedEnvFactory]:
    """``num_workers`` batched envs of ``len(factories) / num_workers`` consecutive copies each.

    Worker ``w`` is seeded ``seed + w``; with one worker this is exactly the single-process env.
    """
    if num_workers < 1 or len(factories) % num_workers:
        raise ValueError(f"split_among_workers: {len(factories)} envs do not split evenly into "
                         f"{num_workers} workers")
    per_worker = len(factories) // num_workers
    return [BatchedEnvFactory(factories[w * per_worker:(w + 1) * per_worker], seed + w)
            for w in range(num_workers)]

