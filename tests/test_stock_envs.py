"""highway-env's own environments behind our interface (envs/stock.py): ids, the scene built from the stock road,
the trajectory action through our tracker, the stock endings in our closed-loop records, the env checkers."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from highway_env.vehicle.behavior import IDMVehicle

import focalad_rl.envs as suite
from focalad_rl.envs.ground_truth import EpisodeLog, Snapshot
from focalad_rl.envs.observation import build_scene
from focalad_rl.envs.simple_plans import constant_velocity_plan
from focalad_rl.envs.stock import STOCK_IDS, make_stock, scenario_name, stock_env_id
from focalad_rl.envs.wrappers import FlattenScene, NormalisedTrajectory
from focalad_rl.evaluation.closed_loop import EpisodeJob, play_episode
from focalad_rl.evaluation.policies import ConstantVelocity


def test_ids_and_names():
    assert stock_env_id("stock:highway-v0") == stock_env_id("highway-v0") == "focalad/stock-highway-v0"
    assert set(STOCK_IDS) <= set(gym.registry)
    with pytest.raises(ValueError, match="racetrack-v0"):
        stock_env_id("stock:racetrack-v0")
    env = suite.make("focalad/stock-merge-v0")  # the suite's make accepts the stock ids
    assert env.unwrapped.config["policy_frequency"] == 2 and env.unwrapped.config["simulation_frequency"] == 10
    env.close()


def test_stock_config_kept():
    """The stock id's own duration, density and lanes stay; only the frequencies change to 2 / 10 Hz."""
    stock = gym.make("highway-v0").unwrapped.config
    ours = make_stock("highway-v0").unwrapped.config
    for key in ("duration", "vehicles_count", "vehicles_density", "lanes_count", "collision_reward"):
        assert ours[key] == stock[key], key
    assert (stock["policy_frequency"], stock["simulation_frequency"]) == (1, 15)
    with pytest.raises(ValueError, match="policy_frequency"):
        make_stock("highway-v0", {"policy_frequency": 1}).reset(seed=0)
    with pytest.raises(ValueError, match="ego_driver"):  # the privileged expert needs our suite's road
        make_stock("highway-v0", {"ego_driver": "expert"})
    with pytest.raises(ValueError, match="observation type 'Kinematics' is not supported"):  # was ignored
        make_stock("highway-v0", {"observation": {"type": "Kinematics"}})
    with pytest.raises(ValueError, match="duration = -1"):
        make_stock("merge-v0", {"duration": -1})


def _hand_built(env, others):
    """Replace the stock traffic by ``others`` [(lane, dx, speed)] relative to the ego; returns the vehicles."""
    base = env.unwrapped
    ego = base.vehicle
    lane = base.road.network.get_lane(ego.lane_index)
    s_ego, _ = lane.local_coordinates(ego.position)
    base.road.vehicles = [ego]
    placed = []
    for lane_id, dx, speed in others:
        other = base.road.network.get_lane(("0", "1", lane_id))
        vehicle = IDMVehicle(base.road, other.position(s_ego + dx, 0.0), other.heading_at(s_ego + dx), speed)
        base.road.vehicles.append(vehicle)
        placed.append(vehicle)
    return placed


def test_scene_equals_the_builder_on_a_hand_built_road():
    env = make_stock("highway-v0", {"warmup": 0.0, "lanes_count": 3})
    env.reset(seed=3)
    base = env.unwrapped
    ego = base.vehicle
    ego_lane = ego.lane_index[2]
    right = min(ego_lane + 1, 2)
    placed = _hand_built(env, [(ego_lane, 20.0, 22.0), (right, -10.0, 27.0), (right, 35.0, 24.0)])
    base.ground_truth = EpisodeLog(scenario="stock-highway", seed=3, adversary_id=-1, adversary_params={})
    base._record(0.0)
    obs = base.observation_type.observe()

    # the same vehicle states written out by hand, in the log's columns, ego first
    rows = [(v.position[0], v.position[1], v.heading, v.speed * np.cos(v.heading), v.speed * np.sin(v.heading),
             v.speed, v.LENGTH, v.WIDTH, v.lane_index[2], 0.0) for v in [ego, *placed]]
    snap = Snapshot(time=0.0, ids=np.arange(4), states=np.array(rows), crashed=np.zeros(4, dtype=bool))
    expected, slot_ids = build_scene([snap], base.road, ego)
    for key, value in expected.items():
        np.testing.assert_allclose(obs[key], value, atol=1e-5, err_msg=key)
    log_ids = base.ground_truth.snapshots[-1].ids  # the adapter's stable ids, in the same order as ours
    np.testing.assert_array_equal(base.observation_type.agent_ids[: len(placed)], log_ids[slot_ids[: len(placed)]])
    # ego frame: the leader 20 m ahead in the ego's lane at (20, 0), a right-hand lane is at negative y
    leader = list(slot_ids).index(1)
    np.testing.assert_allclose(obs["agents"][leader, -1, :2], [20.0, 0.0], atol=1e-4)
    if right != ego_lane:
        behind = list(slot_ids).index(2)
        np.testing.assert_allclose(obs["agents"][behind, -1, :2], [-10.0, -4.0], atol=1e-4)
    assert obs["agents_valid"][: len(placed), -1].all() and not obs["agents_valid"][len(placed):].any()
    np.testing.assert_allclose(base.ground_truth.snapshots[-1].states[:, 8], [ego_lane, ego_lane, right, right])


def test_constant_velocity_holds_speed_on_an_empty_road():
    """The 2 Hz plan through our tracker on the stock road: speed and lane held to the stock time limit."""
    env = make_stock("highway-v0", {"vehicles_count": 0, "duration": 10})
    obs, _ = env.reset(seed=1)
    ego = env.unwrapped.vehicle
    start_speed, start_lane, start_y = ego.speed, ego.lane_index, ego.position[1]
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(constant_velocity_plan(obs))
        steps += 1
        assert abs(info["speed"] - start_speed) < 0.1, (steps, info["speed"])
        assert np.isfinite(info["stock_reward"]) and reward > 0
    assert truncated and not terminated and steps == 20  # 10 s at 2 Hz
    assert ego.lane_index == start_lane and abs(ego.position[1] - start_y) < 0.05
    np.testing.assert_allclose(info["distance"], start_speed * 10.0, rtol=0.01)


def test_stock_collision_ends_the_episode():
    """A stopped car ahead in the ego's lane, driven into at constant velocity: the stock collision rule ends it."""
    env = make_stock("highway-v0", {"vehicles_count": 0})
    obs, _ = env.reset(seed=5)
    _hand_built(env, [(env.unwrapped.vehicle.lane_index[2], 40.0, 0.0)])
    steps, terminated, truncated, stock = 0, False, False, []
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = env.step(constant_velocity_plan(obs))
        steps += 1
        stock.append(info["stock_reward"])
    assert terminated and not truncated and info["crashed"] and steps <= 4  # 40 m at 25 m/s
    assert env.unwrapped.ground_truth.collisions[0]["ids"][0] == 0  # the ego, in the log
    assert info["stock_rewards"]["collision_reward"] == 1.0 and stock[-1] < stock[0]  # the stock penalty


@pytest.mark.slow
def test_stock_collision_is_a_failure_in_our_records():
    """Closed-loop evaluation by scenario name on the stock traffic: an episode that crashes is recorded as a
    collision and a failure, ended before the time limit."""
    records = [play_episode(ConstantVelocity(), EpisodeJob(policy=0, scenario=scenario_name("highway-fast-v0"),
                                                           seed=seed, episode=seed, difficulty=0.0, duration=30.0))
               for seed in range(3)]
    crashed = [r for r in records if r.collided]
    assert crashed, "constant velocity survived 3 stock episodes: no collision to check"
    for record in crashed:
        assert record.failure and not record.completed and record.extra["time_s"] < 30.0
    for record in records:
        assert record.failure == (not record.completed)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", STOCK_IDS)
def test_gymnasium_and_sb3_checkers(env_id):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env
    check_env(gym.make(env_id).unwrapped, skip_render_check=True)
    sb3_check_env(NormalisedTrajectory(FlattenScene(gym.make(env_id))), warn=True)


@pytest.mark.slow
def test_torchrl_check_env_specs():
    from torchrl.envs.utils import check_env_specs

    from focalad_rl.algos.finetune_env import FinetuneEnvFactory
    env = FinetuneEnvFactory("focalad/stock-highway-fast-v0")()
    check_env_specs(env, seed=0)


def test_closed_loop_suites_take_stock_ids():
    from focalad_rl.evaluation.closed_loop import suite_scenarios
    assert suite_scenarios(["stock:highway-v0", "stock-merge", "stock:highway-v0"]) == ["stock-highway",
                                                                                       "stock-merge"]
    with pytest.raises(ValueError, match="racetrack"):
        suite_scenarios(["stock:racetrack-v0"])


def test_merge_map_shows_the_lanes_around_the_ego():
    """merge-v0 has 9 lanes, more than the map's 6: the ones with centre-line points in the sampled stretch
    (the ramp included) are the ones drawn, at every decision."""
    from focalad_rl.envs.observation import MAP_AHEAD, MAP_BEHIND
    env = make_stock("merge-v0")
    obs, _ = env.reset(seed=0)
    base = env.unwrapped
    lanes = [lane for _, to in base.road.network.graph.items() for _, group in to.items() for lane in group]
    assert len(lanes) == 9
    for _ in range(6):
        offsets = np.linspace(-MAP_BEHIND, MAP_AHEAD, obs["map_valid"].shape[1])
        seen = 0
        for lane in lanes:
            s = lane.local_coordinates(base.vehicle.position)[0] + offsets
            seen += bool(((s >= 0) & (s <= lane.length)).any())
        assert 0 < seen <= 6 and int(obs["map_valid"].any(axis=1).sum()) == seen
        obs, _, terminated, truncated, _ = env.step(constant_velocity_plan(obs))
        if terminated or truncated:
            break


# ---------------------------------------------------------------- references, rewards and endings in our records

MERGE_END_X = 370.0  # m: merge-v0's stock _is_terminated fires past it (highway_env/envs/merge_env.py)


@pytest.mark.parametrize("spec", ["lookahead-expert", "search-expert", "escape-rule", "idm-mobil-planner"])
def test_references_drive_merge_v0_to_its_end_and_the_record_says_so(spec):
    """merge-v0 terminates past x = 370 m without a collision: our record names that ending and counts it as
    completed, not as a failure; the privileged experts keep off the acceleration lane that ends in an obstacle."""
    from focalad_rl.evaluation.policies import policy_from_spec
    lanes = []
    record = play_episode(policy_from_spec(spec), EpisodeJob(policy=0, scenario="stock-merge", seed=2, episode=0,
                                                             difficulty=0.0, duration=30.0),
                          on_decision=lambda obs, info, action, env: lanes.append(env.unwrapped.vehicle.lane_index))
    assert record.ending == "end_of_road" and record.completed and not record.failure, record
    assert record.extra["time_s"] < 30.0 and record.progress_m > 250.0
    if spec in ("lookahead-expert", "search-expert"):
        assert ("b", "c", 2) not in lanes


@pytest.mark.parametrize("spec", ["lookahead-expert", "search-expert"])
def test_privileged_references_play_stock_highway(spec):
    from focalad_rl.evaluation.policies import policy_from_spec
    record = play_episode(policy_from_spec(spec), EpisodeJob(policy=0, scenario="stock-highway-fast", seed=1,
                                                             episode=0, difficulty=0.0, duration=3.0))
    assert record.ending == "time_limit" and record.completed and record.extra["steps"] == 6


def test_a_standing_ego_on_merge_v0_ends_at_the_duration():
    """merge-v0 has no time limit of its own, and our action can stop the ego short of the end of the road:
    a set ``duration`` truncates it (the closed loop always sets one); without it the stock rule stands."""
    env = make_stock("merge-v0", {"duration": 5.0})
    env.reset(seed=0)
    stop = np.zeros(12, dtype=np.float32)  # every waypoint at the ego: brake to a standstill
    for steps in range(1, 41):
        _, _, terminated, truncated, info = env.step(stop)
        if terminated or truncated:
            break
    assert truncated and not terminated and steps == 10 and not info["end_of_road"]
    assert make_stock("merge-v0").unwrapped.config["duration"] is None


def test_records_sum_our_reward_and_the_stock_reward():
    """The closed-loop record of a stock episode carries highway-env's episode reward beside ours (per-step
    rewards summed), the table their means; a suite episode has no stock reward."""
    job = EpisodeJob(policy=0, scenario="stock-highway-fast", seed=4, episode=0, difficulty=0.0, duration=4.0)
    record = play_episode(ConstantVelocity(), job)
    env = gym.make("focalad/stock-highway-fast-v0", config={"difficulty": 0.0, "duration": 4.0})
    obs, _ = env.reset(seed=4)
    ours, stock, done = 0.0, 0.0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(constant_velocity_plan(obs))
        ours, stock, done = ours + reward, stock + info["stock_reward"], terminated or truncated
    assert record.stock_reward == pytest.approx(stock) and record.reward == pytest.approx(ours)
    assert 0.0 < record.stock_reward <= record.extra["steps"]  # highway-v0's reward lies in [0, 1] per step
    from focalad_rl.metrics.episode_metrics import closed_loop_table
    nominal = play_episode(ConstantVelocity(), EpisodeJob(policy=0, scenario="nominal", seed=4, episode=0,
                                                          difficulty=0.0, duration=1.0))
    assert nominal.stock_reward is None and nominal.reward is not None
    table = closed_loop_table([record, nominal])
    assert table["scenarios"]["stock-highway-fast"]["stock_reward"] == pytest.approx(stock)
    assert "stock_reward" not in table["scenarios"]["nominal"]
    assert table["all"]["stock_reward"] == pytest.approx(stock)  # the mean over the records that have one


@pytest.mark.parametrize("scenario", ["stock-highway-fast", "stock-merge"])
def test_the_fast_layer_changes_no_record_of_the_adapter(scenario):
    """fast_simulation (on by default) converts the stock road and vehicles, our ego among them: the same
    records, bit for bit, as highway-env's own code."""
    from focalad_rl.evaluation.closed_loop import _record_dict
    from focalad_rl.evaluation.policies import IDMPlannerPolicy

    for policy in (ConstantVelocity(), IDMPlannerPolicy(lane_change=True)):
        records = []
        for fast in (False, True):
            record = _record_dict(play_episode(policy, EpisodeJob(0, scenario, 500_001, 0, 0.5, 6.0,
                                                                  env={"fast_simulation": fast})))
            record["extra"].pop("wall_s")
            records.append(record)
        assert records[0] == records[1]


def test_the_privileged_expert_is_refused_on_stock_envs_in_one_line():
    from focalad_rl.config import ConfigError, load_config
    from focalad_rl.evaluation.closed_loop import compare_closed_loop
    from focalad_rl.evaluation.policies import ExpertPolicy
    from focalad_rl.report.build import ReportConfig

    with pytest.raises(ValueError, match="expert drives the ego inside our suite's simulator") as err:
        compare_closed_loop([ExpertPolicy()], suites=("stock:merge-v0",), episodes_per_scenario=1)
    assert "\n" not in str(err.value)
    with pytest.raises(ConfigError, match=r"'expert' cannot play stock-highway-fast.*references=\[lookahead-expert"):
        load_config(ReportConfig, overrides=["suites=[stock:highway-fast-v0]"])
    kept = load_config(ReportConfig, overrides=["suites=[stock:highway-fast-v0]", "references=[idm-planner]"])
    assert kept.references == ["idm-planner"]
