"""Tracking as the closed loop uses it: ego-frame plans re-issued every 0.5 s hold speed, follow a braking profile
and replay the expert; plus the world-fixed expert replay and the reference curve itself.

The re-planned tests fail on the tracker that compared the reference half a step ahead with the position now
(a constant-velocity plan then accelerated 30 → 36.5 m/s in 6 s).
"""

import gymnasium as gym
import numpy as np
import pytest

import focalad_rl.envs  # noqa: F401
from focalad_rl import scene as S
from focalad_rl.envs.simple_plans import constant_velocity_plan, null_action
from focalad_rl.envs.tracker import PlanReference


def empty_road(speed, duration=6.0):
    env = gym.make("focalad/nominal-v0", config={"traffic_count": 0, "ego_speed": speed, "duration": duration})
    obs, _ = env.reset(seed=1)
    return env, obs


def braking_plan(obs, deceleration):
    """[12] ego-frame waypoints that brake at ``deceleration`` m/s² from the observed speed, then stand."""
    speed = float(obs["ego_status"][0])
    t = np.minimum(S.POLICY_DT * np.arange(1, S.PLAN_STEPS + 1), speed / deceleration)
    return np.stack([speed * t - 0.5 * deceleration * t**2, np.zeros_like(t)], axis=1).reshape(-1)


@pytest.mark.parametrize("speed", [10.0, 20.0, 30.0])
def test_replanned_constant_velocity_holds_speed(speed):
    env, obs = empty_road(speed)
    speeds, done = [], False
    while not done:
        obs, _, term, trunc, _ = env.step(constant_velocity_plan(obs))
        speeds.append(env.unwrapped.vehicle.speed)
        done = term or trunc
    assert len(speeds) == 12 and not term
    assert max(abs(v - speed) for v in speeds) < 0.05, f"speed drifted: {np.round(speeds, 3)}"


#: speed error of a re-planned braking profile: at most 1 % of the planned speed loss (0.2 m/s over 6 s at 3 m/s²)
BRAKING_TOLERANCE = 0.01


@pytest.mark.parametrize("speed, deceleration", [(25.0, 3.0), (30.0, 6.0), (15.0, 1.0)])
def test_replanned_braking_profile_is_tracked(speed, deceleration):
    env, obs = empty_road(speed, duration=15.0)
    for k in range(1, 31):
        obs, _, term, trunc, _ = env.step(braking_plan(obs, deceleration))
        planned = speed - deceleration * S.POLICY_DT * k
        error = env.unwrapped.vehicle.speed - planned
        if planned >= 2.0:  # below, the plan's end is under 0.5 m ahead: the tracker stops (checked next)
            assert abs(error) <= BRAKING_TOLERANCE * (speed - planned) + 1e-6, f"at {k * S.POLICY_DT} s: {error:.3f}"
        if planned <= -deceleration * S.POLICY_DT or trunc:
            break
    assert not term
    if planned < 0:
        assert env.unwrapped.vehicle.speed == 0.0, "it comes to rest and never reverses"


@pytest.mark.parametrize("seed", [2, 7])  # seeds in which the expert changes lanes
def test_replanned_ego_frame_expert_replay(seed):
    """Each decision sends the expert's next 3 s *relative to the expert's own pose*, as a planner would: no
    world-fixed waypoint pulls the car back, so tracking errors accumulate as they do in closed loop."""
    expert_xy, expert_heading = expert_log(seed, duration=20.0, poses=True)
    env = gym.make("focalad/nominal-v0", config={"duration": 17.0})
    env.reset(seed=seed)
    errors, k, done = [], 0, False
    while not done:
        plan, _ = S.world_to_ego(expert_xy[k + 1: k + 7], 0.0, expert_xy[k], expert_heading[k])
        _, _, term, trunc, _ = env.step(plan.reshape(-1))
        k += 1
        errors.append(float(np.linalg.norm(env.unwrapped.vehicle.position - expert_xy[k])))
        done = term or trunc
    assert not term, "the replay did not crash"
    # the bar is 0.5 m at 1 s; the fixed tracker gives 0.07 m (the old one 0.19 m, and 0.47 m at 3 s)
    assert errors[1] < 0.15, f"error at 1 s: {errors[1]:.3f} m"
    assert errors[5] < 0.25, f"error at 3 s: {errors[5]:.3f} m"


def expert_log(seed, duration, poses=False):
    env = gym.make("focalad/nominal-v0", config={"ego_driver": "expert", "duration": duration})
    env.reset(seed=seed)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(null_action())
        done = term or trunc
    log = env.unwrapped.ground_truth
    start = next(i for i, s in enumerate(log.snapshots) if abs(s.time) < 1e-9)
    xy = np.array([s.states[0, :2] for s in log.snapshots[start:]])
    if poses:
        return xy, np.array([s.states[0, 2] for s in log.snapshots[start:]])
    return xy, {s.states[0, 8] for s in log.snapshots}


@pytest.mark.parametrize("seed", [2, 7])  # seeds in which the expert changes lanes
def test_replaying_expert_future_tracks_the_expert(seed):
    expert_xy, lanes = expert_log(seed, duration=20.0)
    assert len(lanes) > 1, "the expert changed lanes, so lateral tracking is exercised"
    env = gym.make("focalad/nominal-v0", config={"duration": 17.0})
    env.reset(seed=seed)
    errors, k, done = [], 0, False
    while not done:
        ego = env.unwrapped.vehicle
        plan, _ = S.world_to_ego(expert_xy[k + 1: k + 7], 0.0, ego.position, ego.heading)
        _, _, term, trunc, _ = env.step(plan.reshape(-1))
        k += 1
        errors.append(float(np.linalg.norm(env.unwrapped.vehicle.position - expert_xy[k])))
        done = term or trunc
    assert not term, "the replay did not crash"
    assert errors[1] < 0.5, f"error at 1 s: {errors[1]:.3f} m"
    assert errors[5] < 1.0, f"error at 3 s: {errors[5]:.3f} m"
    assert max(errors) < 1.0, f"worst error over the episode: {max(errors):.3f} m"


def test_reference_interpolates_waypoints_and_extrapolates():
    waypoints = np.array([[5.0 * k, 0.0] for k in range(1, 7)])  # 10 m/s straight
    ref = PlanReference(waypoints, origin=np.zeros(2), velocity=np.array([10.0, 0.0]))
    for t in (0.0, 0.25, 1.0, 2.75):
        p, v, a = ref.state(t)
        np.testing.assert_allclose(p, [10.0 * t, 0.0], atol=1e-9)
        np.testing.assert_allclose(v, [10.0, 0.0], atol=1e-9)
        np.testing.assert_allclose(a, [0.0, 0.0], atol=1e-9)
    p, v, _ = ref.state(3.5)
    np.testing.assert_allclose(p, [35.0, 0.0])
