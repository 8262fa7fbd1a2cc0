"""Reference planners through the 2 Hz waypoint interface: the lookahead expert (privileged, a copy of the
simulator) and the rule-based IDM planner (observation only)."""

import gymnasium as gym
import numpy as np
import pytest

import focalad_rl.envs  # noqa: F401
from focalad_rl.envs.idm_planner import IDMParameters, IDMPlanner, idm_acceleration
from focalad_rl.envs.lookahead import LookaheadExpert, expert_future, simulator_copy
from focalad_rl.envs.simple_plans import constant_velocity_plan, null_action
from focalad_rl.evaluation.closed_loop import compare_closed_loop
from focalad_rl.evaluation.policies import REFERENCE_POLICIES, policy_from_spec
from focalad_rl.scene import env_id


@pytest.mark.parametrize("scenario", ["cut-in", "sudden-brake"])
def test_the_copys_future_is_the_real_future_bit_for_bit(scenario):
    env = gym.make(env_id(scenario), config={"ego_driver": "expert"})
    env.reset(seed=3)
    for _ in range(4):
        env.step(null_action())
    copy = simulator_copy(env)
    for _ in range(6):
        env.step(null_action())
        copy.step(null_action())
        real = {v.agent_id: (*v.position, v.heading, v.speed) for v in env.unwrapped.road.vehicles}
        copied = {v.agent_id: (*v.position, v.heading, v.speed) for v in copy.road.vehicles}
        assert real == copied  # exact equality, every vehicle, traffic spawned on the way included


def test_expert_future_leaves_the_real_env_untouched():
    env = gym.make("focalad/nominal-v0")
    env.reset(seed=5)
    before = [(*v.position, v.speed) for v in env.unwrapped.road.vehicles]
    snapshots = len(env.unwrapped.ground_truth.snapshots)
    future, failed = expert_future(env)
    assert future.shape == (6, 2) and not failed
    assert [(*v.position, v.speed) for v in env.unwrapped.road.vehicles] == before
    assert len(env.unwrapped.ground_truth.snapshots) == snapshots
    assert np.all(np.diff(future[:, 0]) > 0)  # it drives forward


def play(scenario, seed, act, difficulty=0.5):
    env = gym.make(env_id(scenario), config={"difficulty": difficulty})
    obs, _ = env.reset(seed=seed)
    done = term = False
    while not done:
        obs, _, term, trunc, _ = env.step(act(obs, env))
        done = term or trunc
    return bool(term)


@pytest.mark.parametrize("scenario", ["sudden-brake", "merge"])
def test_lookahead_expert_survives_what_constant_velocity_crashes_into(scenario):
    planner = LookaheadExpert()
    seeds = range(500_000, 500_003)
    assert all(play(scenario, s, lambda obs, env: constant_velocity_plan(obs)) for s in seeds)
    assert not any(play(scenario, s, lambda obs, env: planner.plan(env)) for s in seeds)


def test_idm_acceleration_follows_the_model():
    p = IDMParameters()
    assert idm_acceleration(30.0, 30.0, np.inf, 0.0, p) == pytest.approx(0.0)  # free road at target speed
    assert idm_acceleration(0.0, 30.0, np.inf, 0.0, p) == pytest.approx(p.max_acceleration)
    # standing at exactly the minimum gap behind a standing car: the interaction term cancels the free term
    assert idm_acceleration(0.0, 30.0, p.min_gap, 0.0, p) == pytest.approx(0.0)
    assert idm_acceleration(25.0, 30.0, 20.0, 15.0, p) < -p.comfortable_braking  # closing fast: brake hard


def test_idm_planner_brakes_behind_a_braking_leader_and_keeps_its_lane():
    planner = IDMPlanner()
    seeds = range(500_000, 500_003)
    assert all(play("sudden-brake", s, lambda obs, env: constant_velocity_plan(obs)) for s in seeds)
    assert not any(play("sudden-brake", s, lambda obs, env: planner.plan(obs)) for s in seeds)
    env = gym.make("focalad/nominal-v0", config={"traffic_count": 0, "ego_speed": 20.0})
    obs, _ = env.reset(seed=0)
    plan = planner.plan(obs).reshape(6, 2)
    assert np.all(np.abs(plan[:, 1]) < 0.05) and np.all(np.diff(plan[:, 0]) > 9.9)  # accelerates to the limit


def test_reference_rows_by_name_in_the_evaluator():
    policies = [policy_from_spec(name) for name in REFERENCE_POLICIES]
    assert [p.name for p in policies] == ["expert", "lookahead-expert", "idm-planner", "idm-mobil-planner",
                                          "escape-rule", "constant-velocity"]
    result = compare_closed_loop(policies, suites=["sudden-brake"], episodes_per_scenario=2)
    failures = {name: r["table"]["scenarios"]["sudden-brake"]["failure"]["events"]
                for name, r in result["policies"].items()}
    assert failures["constant-velocity"] == 2
    assert failures["lookahead-expert"] == 0 and failures["idm-planner"] == 0
    assert all("failure" in rec for rec in result["policies"]["idm-planner"]["records"])
