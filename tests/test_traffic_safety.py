"""Traffic that a driver can survive: nobody enters behind the ego too fast to stop, nobody reverses, and the
policy-driven ego announces the lane it is heading for."""

import gymnasium as gym
import numpy as np
import pytest

import focalad_rl.envs  # noqa: F401
from focalad_rl import scene as S
from focalad_rl.envs import road
from focalad_rl.envs.road import SPAWN_BRAKING, SPAWN_REACTION, safe_entry_speed


def stop_plan(obs, deceleration=6.0):
    """[12] ego-frame waypoints braking to a standstill and standing there."""
    speed = float(obs["ego_status"][0])
    t = np.minimum(S.POLICY_DT * np.arange(1, S.PLAN_STEPS + 1), speed / deceleration)
    return np.stack([speed * t - 0.5 * deceleration * t**2, np.zeros_like(t)], axis=1).reshape(-1)


def test_safe_entry_speed_solves_the_stopping_equation():
    v = safe_entry_speed(40.0, 0.0)
    assert v * SPAWN_REACTION + v**2 / (2 * SPAWN_BRAKING) == pytest.approx(40.0)
    assert v == pytest.approx(17.6, abs=0.1)  # not the 24-30 m/s traffic used to enter at behind a stopped ego
    assert safe_entry_speed(55.0, 25.0) > 27.0  # far behind a moving ego, faster traffic still enters


def run_standing_ego(seed):
    """The ego brakes to a stop at once and stands for 20 s in nominal traffic; returns (crashed, min speed)."""
    env = gym.make("focalad/nominal-v0", config={"duration": 20.0})
    obs, _ = env.reset(seed=seed)
    lowest, done, term = np.inf, False, False
    while not done:
        obs, _, term, trunc, _ = env.step(stop_plan(obs))
        lowest = min(lowest, min(v.speed for v in env.unwrapped.road.vehicles))
        done = term or trunc
    return bool(term), lowest


@pytest.mark.parametrize("seed", range(4))
def test_a_standing_ego_is_never_rear_ended_and_nobody_reverses(seed):
    crashed, lowest = run_standing_ego(seed)
    assert not crashed, "traffic entering behind a stopped ego can always stop"
    assert lowest >= 0.0, f"a vehicle reversed (speed {lowest:.3f} m/s)"


def test_without_the_entry_rule_a_standing_ego_gets_rear_ended(monkeypatch):
    """The test above can fail: with entry speeds unbounded (the old spawn) some seed ends in a rear-end."""
    monkeypatch.setattr(road, "safe_entry_speed", lambda gap, ego_speed: np.inf)
    assert any(run_standing_ego(seed)[0] for seed in range(4))


def test_policy_ego_announces_the_lane_its_plan_ends_in():
    env = gym.make("focalad/nominal-v0", config={"traffic_count": 0})
    obs, _ = env.reset(seed=0)
    ego = env.unwrapped.vehicle
    start = ego.lane_index
    left = 1 if start[2] > 0 else -1  # ego-frame y is to the left; lane 0 is the leftmost
    speed = float(obs["ego_status"][0])
    t = S.POLICY_DT * np.arange(1, S.PLAN_STEPS + 1)
    plan = np.stack([speed * t, left * 4.0 * np.clip(t / 2.5, 0, 1)], axis=1).reshape(-1)
    env.step(plan)
    assert ego.target_lane_index == (start[0], start[1], start[2] - left)


def test_a_backward_plan_stops_the_car_without_steering_off():
    env = gym.make("focalad/nominal-v0", config={"traffic_count": 0, "ego_speed": 5.0})
    env.reset(seed=0)
    backwards = np.stack([-0.8 * np.arange(1, 7), np.zeros(6)], axis=1).reshape(-1)
    for _ in range(6):
        _obs, _, term, _, _ = env.step(backwards)
        ego = env.unwrapped.vehicle
        assert not term and ego.speed >= 0.0 and abs(ego.heading) < 0.05
    assert ego.speed == 0.0
