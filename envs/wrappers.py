"""Wrappers for libraries that want flat vectors and unit boxes: SB3's ``MlpPolicy`` gets the scene as one
``Box`` (:class:`FlattenScene`) and, for the trajectory action, a [-1, 1]^12 action (:class:`NormalisedTrajectory`).
Both training (``algos/sb3_baseline.py``) and evaluation (``evaluation/policies.SB3Policy``) use them."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from focalad_rl import scene as S
from focalad_rl.action import ACTION_SHAPE, X_RANGE, Y_RANGE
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


#: the normalised action box: waypoint k (t_k = 0.5 k s) spans x in [0, 2 V_REF t_k], y in ±Y_SPAN t_k / 3 s
V_REF = 20.0  # m/s: the zero action drives straight ahead at this speed
Y_SPAN = 8.0  # m at 3 s: two lanes either side
_T = S.POLICY_DT * np.arange(1, S.PLAN_STEPS + 1)  # [6] s
_LOW = np.stack([np.zeros_like(_T), -Y_SPAN * _T / _T[-1]], axis=1).reshape(-1)
_HIGH = np.stack([2 * V_REF * _T, Y_SPAN * _T / _T[-1]], axis=1).reshape(-1)
assert _LOW[0::2].min() >= X_RANGE[0] and _HIGH[0::2].max() <= X_RANGE[1]  # inside the env's box
assert _LOW[1::2].min() >= Y_RANGE[0] and _HIGH[1::2].max() <= Y_RANGE[1]


def normalised_to_waypoints(action: Any) -> np.ndarray:
    """[12] normalised action in [-1, 1] (clipped) → [12] ego-frame waypoints x0, y0, …, x5, y5 (m), float32."""
    a = np.clip(np.asarray(action, dtype=np.float64).reshape(ACTION_SHAPE), -1.0, 1.0)
    return (_LOW + (a + 1.0) * 0.5 * (_HIGH - _LOW)).astype(np.float32)


def waypoints_to_normalised(waypoints: Any, clip: bool = True) -> np.ndarray:
    """The inverse of :func:`normalised_to_waypoints`: [..., 12] ego-frame waypoints x0, y0, …, x5, y5 (m) →
    [..., 12] normalised action, float32, clipped to [-1, 1] unless ``clip`` is false (the forward map clips
    there, so a waypoint outside the box has no exact preimage)."""
    a = 2.0 * (np.asarray(waypoints, dtype=np.float64) - _LOW) / (_HIGH - _LOW) - 1.0
    return (np.clip(a, -1.0, 1.0) if clip else a).astype(np.float32)


class NormalisedTrajectory(gym.ActionWrapper):
    """The trajectory action as a [-1, 1]^12 ``Box`` (see :func:`normalised_to_waypoints` for the mapping)."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=ACTION_SHAPE, dtype=np.float32)

    def action(self, action):
        return normalised_to_waypoints(action)
