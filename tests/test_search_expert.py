"""The search expert (privileged: lane × acceleration candidates in copies of the simulator): its candidate plans,
the exactness of the copies it plays them in, that searching leaves the real episode untouched, and that it
survives what a lane keeper cannot."""

import math

import gymnasium as gym
import numpy as np
import pytest
from test_reference_planners import play as play_episode  # tests/ is on sys.path

import focalad_rl.envs  # noqa: F401
from focalad_rl.envs.lookahead import simulator_copy
from focalad_rl.envs.search_expert import PREFERENCE, Candidate, SearchExpert, candidate_action, travelled
from focalad_rl.envs.simple_plans import constant_velocity_plan
from focalad_rl.evaluation.closed_loop import compare_closed_loop
from focalad_rl.evaluation.policies import BASELINE_NAMES, policy_from_spec
from focalad_rl.scene import env_id


def states(env):
    return {v.agent_id: (*v.position, v.heading, v.speed, v.crashed) for v in env.unwrapped.road.vehicles}


def test_travelled_brakes_to_a_stop_and_speeds_up_to_the_top_speed():
    t = np.array([1.0, 2.0, 10.0])
    assert travelled(20.0, -8.0, t, 30.0) == pytest.approx([16.0, 24.0, 25.0])  # stops after 2.5 s: v²/2a = 25 m
    assert travelled(28.0, 1.0, t, 30.0) == pytest.approx([28.5, 58.0, 298.0])  # 30 m/s from t = 2 s on
    assert travelled(25.0, 0.0, t, 30.0) == pytest.approx(25.0 * t)


def test_a_candidate_plan_moves_one_lane_over_and_follows_its_acceleration():
    env = gym.make("focalad/nominal-v0", config={"traffic_count": 0})
    env.reset(seed=1)
    base = env.unwrapped
    lane = base.vehicle.lane_index[2]
    target = lane - 1 if lane > 0 else lane + 1
    plan = candidate_action(base, Candidate(target - lane, -4.0), target).reshape(6, 2)
    # ego frame: y left; lane 0 is the leftmost, so a lower lane index lies to the left (y > 0), 4 m over
    assert plan[-1, 1] == pytest.approx(4.0 * (lane - target), abs=0.2)
    speed = base.vehicle.speed
    assert plan[-1, 0] == pytest.approx(speed * 3.0 - 0.5 * 4.0 * 9.0, abs=0.2)


def test_a_copy_stepped_with_trajectory_actions_is_the_real_future_bit_for_bit():
    env = gym.make(env_id("cut-in"), config={"difficulty": 1.0})
    obs, _ = env.reset(seed=500_003)
    for _ in range(3):
        obs, *_ = env.step(constant_velocity_plan(obs))
    base = env.unwrapped
    copy = simulator_copy(env)
    lane = base.vehicle.lane_index[2]
    candidate = Candidate(-1 if lane > 0 else 1, -1.0)  # a lane change: the adversary and traffic react to it
    for _ in range(8):
        action = candidate_action(base, candidate, lane + candidate.lane_shift)
        assert np.array_equal(action, candidate_action(copy, candidate, lane + candidate.lane_shift))
        env.step(action)
        copy.time += 1 / copy.config["policy_frequency"]
        copy._simulate(action)  # what the search plays: the step without observation and reward
        assert states(env) == {v.agent_id: (*v.position, v.heading, v.speed, v.crashed)
                               for v in copy.road.vehicles}  # exact, traffic spawned on the way included


def test_searching_leaves_the_real_episode_as_a_replay_of_its_actions():
    config = {"difficulty": 1.0, "duration": 8.0}
    env = gym.make(env_id("tailgate"), config=config)
    env.reset(seed=500_000)
    planner = SearchExpert()
    actions, trace, tried = [], [], 0
    done = False
    while not done:
        actions.append(planner.plan(env))
        tried += planner.last_tried
        _, _, term, trunc, _ = env.step(actions[-1])
        trace.append(states(env))
        done = term or trunc
    assert tried > len(actions)  # it did search (more than one candidate at some decision)
    replay = gym.make(env_id("tailgate"), config=config)
    replay.reset(seed=500_000)
    for action, expected in zip(actions, trace):
        replay.step(action)
        assert states(replay) == expected


def play(scenario, seed, act, difficulty=1.0):
    """Whether ``act`` fails the episode (the reference planners' episode loop, at difficulty 1.0 here)."""
    return play_episode(scenario, seed, act, difficulty)


@pytest.mark.parametrize("scenario", ["tailgate", "sudden-brake", "merge"])
def test_search_expert_survives_what_constant_velocity_crashes_into(scenario):
    seeds = range(500_000, 500_002)
    assert all(play(scenario, s, lambda obs, env: constant_velocity_plan(obs)) for s in seeds)
    planner = SearchExpert()
    assert not any(play(scenario, s, lambda obs, env: planner.plan(env)) for s in seeds)


def test_it_reports_a_future_it_cannot_survive():
    env = gym.make("focalad/nominal-v0", config={"traffic_count": 0})
    env.reset(seed=0)
    planner = SearchExpert(candidates=(Candidate(0, 0.0),))
    planner.plan(env)
    assert not planner.last_future_failed and planner.last_tried == 1
    env.unwrapped.vehicle.crashed = True  # a wrecked ego terminates at once in every copy
    planner.plan(env)
    assert planner.last_future_failed


def test_the_reference_row_by_name():
    assert "search-expert" in BASELINE_NAMES
    policy = policy_from_spec("search-expert")
    assert policy.name == "search-expert" and policy.privileged
    with pytest.raises(ValueError, match="privileged"):
        policy.act({})
    assert PREFERENCE[0] == Candidate(0, 1.5) and math.isfinite(PREFERENCE[-1].acceleration)
    with pytest.raises(ValueError, match="horizon"):
        SearchExpert(horizon=0.1)


def test_the_evaluator_drives_it_by_name_with_the_env():
    result = compare_closed_loop([policy_from_spec("search-expert")], suites=["tailgate"], episodes_per_scenario=1,
                                 difficulty=1.0, duration=8.0)
    record = result["policies"]["search-expert"]["records"][0]
    assert not record["failure"] and record["progress_m"] > 100.0  # survives, and does not just stop
