"""The fast layer is exact on our own suite: same seeds and actions → identical episodes, every scenario."""

import gymnasium as gym
import numpy as np
import pytest

import focalad_rl.envs as E
from focalad_rl.envs.simple_plans import constant_velocity_plan, null_action


def episode(env_id: str, seed: int, fast: bool, driver: str) -> list[np.ndarray]:
    env = gym.make(env_id, config={"fast_simulation": fast, "ego_driver": driver, "duration": 6.0})
    obs, _info = env.reset(seed=seed)
    out, done = [], False
    while not done:
        action = null_action() if driver == "expert" else constant_velocity_plan(obs)
        obs, reward, term, trunc, _info = env.step(action)
        road = env.unwrapped.road
        states = np.array([[*v.position, v.heading, v.speed, float(v.crashed)] for v in road.vehicles])
        out += [states, *(obs[k] for k in sorted(obs)), np.array([reward, term, trunc])]
        done = term or trunc
    return out


@pytest.mark.parametrize("env_id", E.SUITE_IDS)
@pytest.mark.parametrize("driver", ["expert", "policy"])
def test_fast_and_stock_episodes_are_identical(env_id, driver):
    for seed in (0, 1):
        stock, fast = episode(env_id, seed, False, driver), episode(env_id, seed, True, driver)
        assert len(stock) == len(fast)
        for a, b in zip(stock, fast):
            assert a.shape == b.shape and np.array_equal(a, b)
