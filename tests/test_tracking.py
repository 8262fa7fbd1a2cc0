"""Expert replay: feeding the expert's logged future back as the trajectory action reproduces its motion."""

import gymnasium as gym
import numpy as np
import pytest

import focalad_rl.envs  # noqa: F401
from focalad_rl import scene as S
from focalad_rl.envs.policies import null_action
from focalad_rl.envs.tracker import PlanReference


def expert_log(seed, duration):
    env = gym.make("focalad/nominal-v0", config={"ego_driver": "expert", "duration": duration})
    env.reset(seed=seed)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(null_action())
        done = term or trunc
    log = env.unwrapped.ground_truth
    start = next(i for i, s in enumerate(log.snapshots) if abs(s.time) < 1e-9)
    return np.array([s.states[0, :2] for s in log.snapshots[start:]]), {s.states[0, 8] for s in log.snapshots}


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
