"""Wrappers for libraries that want flat vectors: SB3's ``MlpPolicy`` gets the scene as one ``Box``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from focalad_rl import scene as S
from focalad_rl.envs.observation import POSITION_BOUND

FLAT_SIZE = sum(int(np.prod(S.SCENE_FIELDS[k].shape)) for k in S.OBSERVATION_KEYS)


def flatten_scene(obs: dict[str, np.ndarray]) -> np.ndarray:
    """[FLAT_SIZE] float32: the observation keys in contract order, masks as 0/1."""
    return np.concatenate([np.asarray(obs[k], dtype=np.float32).reshape(-1) for k in S.OBSERVATION_KEYS])


class FlattenScene(gym.ObservationWrapper):
    """Scene Dict observation → flat ``Box`` (for ``MlpPolicy``); the contract order is fixed."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.observation_space = gym.spaces.Box(-POSITION_BOUND, POSITION_BOUND, shape=(FLAT_SIZE,),
                                                dtype=np.float32)

    def observation(self, observation):
        return flatten_scene(observation)
