"""torchrl adapters: a picklable env factory for ``GymEnv``-style wrappers, ``SerialEnv`` and ``ParallelEnv``.

torchrl's worker processes start with *spawn*, so a factory must be importable and must import ``highway_env``
and ``focalad_rl.envs`` itself (that import registers the ids) — :class:`EnvFactory` does both in ``__call__``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import highway_env  # noqa: F401  (spawned workers start with an empty registry)
from torchrl.envs import GymWrapper

import focalad_rl.envs as suite


@dataclass
class EnvFactory:
    """``EnvFactory("focalad/cut-in-v0", {"difficulty": 0.7})()`` → a torchrl ``GymWrapper``.

    Attributes:
        env_id: one of ``focalad_rl.envs.SUITE_IDS``.
        config: env config overrides (see envs/params.py).
        device: torchrl device of the wrapper's outputs.
    """

    env_id: str
    config: dict[str, Any] = field(default_factory=dict)
    device: str = "cpu"

    def __call__(self):
        if self.env_id not in suite.SUITE_IDS:
            raise ValueError(f"unknown scenario id '{self.env_id}' (known: {', '.join(suite.SUITE_IDS)})")
        return GymWrapper(gym.make(self.env_id, config=dict(self.config)), device=self.device)
