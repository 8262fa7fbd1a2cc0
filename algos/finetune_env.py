"""The fine-tuning environment: the suite's mixture env as torchrl sees it during PPO.

``GymWrapper`` (reading ``crashed`` and ``agent_ids`` from info; the action is the 12 executed waypoints) →
``StepCounter`` (``step_count``, which the collection policy reads to hold its exploration noise) → ``RewardSum``
(episode return in ``episode_reward``). ``num_envs`` copies, each with its share of the curriculum: the
adversarial probability ramps over ``ramp_frames / num_envs`` of its own steps, so the schedule is the same
whichever process steps the copy. A collector worker (or the single process) runs its copies in a ``SerialEnv``
built by :class:`BatchedEnvFactory`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import highway_env  # noqa: F401  (spawned workers start with an empty registry)
import torch
from torchrl.data import Categorical, Unbounded
from torchrl.envs import Compose, GymWrapper, RewardSum, SerialEnv, StepCounter, TransformedEnv
from torchrl.envs.gym_like import default_info_dict_reader

import focalad_rl.envs as suite
from focalad_rl import scene as S

BOOL_SPEC = Categorical(2, shape=(), dtype=torch.bool)
#: the simulator's stable vehicle id in each agent slot (-1 empty), per step: what hindsight labels track
IDS_SPEC = Unbounded(shape=(S.NUM_AGENTS,), dtype=torch.int64)


@dataclass(eq=False)  # hashable by identity: torchrl puts the factories in a set
class FinetuneEnvFactory:
    """``FinetuneEnvFactory("focalad/cut-in-v0", {"difficulty": 0.7})()`` → the torchrl env PPO trains in.

    Picklable and spawn-safe: a spawned worker that unpickles it imports this module, which imports
    ``highway_env`` and ``focalad_rl.envs`` (registering the ids). ``env_id`` is one of
    ``focalad_rl.envs.SUITE_IDS`` (anything else: ``ValueError``); ``config`` holds env config overrides
    (envs/config.py).
    """

    env_id: str
    config: dict[str, Any] = field(default_factory=dict)

    def __call__(self):
        base = GymWrapper(suite.make(self.env_id, config=dict(self.config)))
        # declared bool (the env's info is a bool): inferred, the spec said float32 and check_env_specs failed
        base.set_info_dict_reader(default_info_dict_reader(["crashed", "agent_ids"],
                                                           spec={"crashed": BOOL_SPEC, "agent_ids": IDS_SPEC}))
        return TransformedEnv(base, Compose(StepCounter(), RewardSum()))  # step_count: held exploration noise


@dataclass(eq=False)
class BatchedEnvFactory:
    """Picklable factory of a seeded ``SerialEnv`` over ``factories``: batch size [len(factories)]."""

    factories: list[FinetuneEnvFactory]
    seed: int

    def __call__(self):
        env = SerialEnv(len(self.factories), list(self.factories))
        env.set_seed(self.seed)
        return env


def env_factories(env_id: str, env_config: dict, num_envs: int, curriculum: dict | None,
                  frames_done: int, total_frames: int, difficulties: list[float] | None = None
                  ) -> list[FinetuneEnvFactory]:
    """One factory per fine-tuning env, each carrying its own slice of the curriculum.

    Args:
        curriculum: {"start", "end", "ramp_fraction"} of the whole run, or None for a fixed mixture.
        frames_done: frames already collected (a resumed run continues the schedule).
        difficulties: env i trains at ``difficulties[i % len]`` (None or empty: ``env_config``'s difficulty).
    """
    factories = []
    for index in range(num_envs):
        config = dict(env_config)
        if difficulties:
            config["difficulty"] = float(difficulties[index % len(difficulties)])
        if curriculum is not None:
            config["curriculum"] = curriculum_slice(curriculum, num_envs, frames_done, total_frames)
        factories.append(FinetuneEnvFactory(env_id, config))
    return factories


def curriculum_slice(curriculum: dict, num_envs: int, frames_done: int, total_frames: int) -> dict:
    """One env's share of a run's curriculum: the mixture env's ``curriculum`` config (envs/mixture.py).

    Args:
        curriculum: {"start", "end", "ramp_fraction"} of the whole run (``CurriculumConfig`` as a dict).
        num_envs: envs that split the run's frames evenly.
        frames_done, total_frames: decisions of the whole run, summed over the envs.

    Returns:
        {"start", "end", "ramp_frames", "frames_done"}, the last two in this env's own decision steps.
    """
    return {"start": float(curriculum["start"]), "end": float(curriculum["end"]),
            "ramp_frames": int(curriculum["ramp_fraction"] * total_frames) // num_envs,
            "frames_done": frames_done // num_envs}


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

