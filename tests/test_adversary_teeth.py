"""Issue 14's adversaries fire against a lane keeper whatever its speed: the cut-in car reaches its gap and cuts
in, the blind-spot car squeezes in ahead of an ego that never moves over."""

import gymnasium as gym
import pytest

import focalad_rl.envs  # noqa: F401
from focalad_rl.envs.idm_planner import IDMPlanner
from focalad_rl.envs.simple_plans import constant_velocity_plan
from focalad_rl.scene import env_id


def phases(scenario: str, driver, seeds, seconds: float = 8.0) -> list[str]:
    env = gym.make(env_id(scenario), config={"difficulty": 0.5, "duration": seconds})
    out = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            obs, _, term, trunc, _ = env.step(driver(obs))
            done = term or trunc
        out.append(env.unwrapped.adversary.phase)
    return out


@pytest.mark.parametrize("driver", [constant_velocity_plan, IDMPlanner().plan], ids=["constant-velocity", "idm"])
def test_the_cut_in_fires_against_lane_keepers(driver):
    # before issue 14 an ego that drove on (or sped up) outran the cut-in car in most draws (53 and 63 of 80 never
    # left "wait"); now it keeps station whatever the ego does, and only a slow car ahead of it in its own lane
    # (seed 910_005: it may not pass, and never gets its gap) still keeps it waiting
    assert phases("cut-in", driver, range(910_000, 910_006)).count("wait") <= 1


def test_the_blind_spot_car_squeezes_in_ahead_of_a_lane_keeper():
    # before issue 14 its attack only fired when the ego moved over: 0 of 80 draws for lane keepers
    assert set(phases("blind-spot", IDMPlanner().plan, range(910_000, 910_004))) == {"in"}
