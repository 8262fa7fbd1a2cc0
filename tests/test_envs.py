"""The scenario suite: registration, the three checkers, reproducibility, bad input, reward terms."""

import gymnasium as gym
import numpy as np
import pytest

import focalad_rl.envs as E
from focalad_rl.envs.simple_plans import constant_velocity_plan
from focalad_rl.envs.wrappers import FlattenScene
from focalad_rl.scene import scene_from_observation, validate_scene

SHORT = {"duration": 3.0}


@pytest.mark.parametrize("env_id", E.SUITE_IDS)
def test_gymnasium_checker_and_scene_contract(env_id):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, config=SHORT)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=3)
    validate_scene(scene_from_observation(obs), where=env_id)
    assert info["scenario"] in ("nominal", env_id.split("/")[1][:-3]) or env_id.endswith("adversarial-v0")
    assert obs["agents_valid"].any(), "traffic is visible"
    assert obs["ego_hist"][-1, 0] == 0.0 and obs["ego_hist"][-1, 2] == pytest.approx(1.0)


@pytest.mark.parametrize("env_id", E.SUITE_IDS)
def test_sb3_checker_with_flattening_wrapper(env_id):
    from stable_baselines3.common.env_checker import check_env

    check_env(FlattenScene(gym.make(env_id, config=SHORT)), warn=False)


def test_sees_vehicles_behind_the_ego():
    env = gym.make("focalad/tailgate-v0", config=SHORT)
    obs, _ = env.reset(seed=0)
    xs = obs["agents"][:, -1, 0][obs["agents_valid"][:, -1].astype(bool)]
    assert (xs < 0).any()


def test_episode_is_reproducible_from_id_config_seed():
    def rollout():
        env = gym.make("focalad/adversarial-v0", config={"duration": 5.0})
        obs, info = env.reset(seed=11)
        out = [obs["agents"].copy()]
        done = False
        while not done:
            obs, r, term, trunc, info = env.step(constant_velocity_plan(obs))
            out.append(obs["agents"].copy())
            out.append(np.array([r]))
            done = term or trunc
        return out, info["adversary"]

    a, adv_a = rollout()
    b, adv_b = rollout()
    assert adv_a == adv_b
    assert all(np.array_equal(x, y) for x, y in zip(a, b)) and len(a) == len(b)


@pytest.mark.parametrize("bad, needle", [
    (np.zeros(11), r"shape \[11\]"),
    (np.full(12, np.nan), "not finite"),
    (np.r_[np.zeros(10), 500.0, 0.0], "waypoint 5 x = 500.000 m is out of range"),
    ("left", "numeric"),
])
def test_bad_actions_are_refused_by_name_and_nothing_moves(bad, needle):
    env = gym.make("focalad/nominal-v0", config=SHORT)
    env.reset(seed=0)
    before = env.unwrapped.vehicle.position.copy(), env.unwrapped.time
    with pytest.raises(ValueError, match=needle):
        env.step(bad)
    assert np.array_equal(env.unwrapped.vehicle.position, before[0]) and env.unwrapped.time == before[1]


@pytest.mark.parametrize("config, needle", [
    ({"difficulty": 1.5}, r"'difficulty' = 1.5 is out of range \[0.0, 1.0\]"),
    ({"nope": 1}, "'nope' is unknown"),
    ({"reward": {"colision": 1.0}}, "'reward.colision' is unknown"),
    ({"adversary": {"time_gap": 9.0}}, r"'time_gap' = 9.0 is out of range \[0.3, 1.2\]"),
    ({"adversary": {"brake": 1.0}}, "'brake' is unknown for scenario 'cut-in'"),
    ({"ego_driver": "robot"}, "not one of"),
])
def test_bad_config_is_refused_by_name(config, needle):
    with pytest.raises(ValueError, match=needle):
        env = gym.make("focalad/cut-in-v0", config=config)
        env.reset(seed=0)


def test_unknown_scenario_id_is_named():
    with pytest.raises(ValueError, match="unknown scenario id 'focalad/cutin-v0'"):
        E.make("focalad/cutin-v0")


def test_adversary_parameters_follow_difficulty_and_overrides():
    easy = gym.make("focalad/sudden-brake-v0", config={**SHORT, "difficulty": 0.0})
    hard = gym.make("focalad/sudden-brake-v0", config={**SHORT, "difficulty": 1.0})
    decel_easy = [easy.reset(seed=s)[1]["adversary"]["brake_decel"] for s in range(5)]
    decel_hard = [hard.reset(seed=s)[1]["adversary"]["brake_decel"] for s in range(5)]
    assert max(decel_easy) <= 6.75 + 1e-9 and min(decel_hard) >= 8.25 - 1e-9
    fixed = gym.make("focalad/sudden-brake-v0", config={**SHORT, "adversary": {"brake_decel": 7.0}})
    assert fixed.reset(seed=0)[1]["adversary"]["brake_decel"] == 7.0


def test_collision_ends_episode_with_penalty_and_terms_are_reported():
    env = gym.make("focalad/sudden-brake-v0", config={"duration": 20.0, "difficulty": 1.0})
    obs, info = env.reset(seed=0)
    assert set(info["rewards"]) == {"progress", "lane_centre", "collision", "offroad", "ttc", "jerk"}
    done, rewards = False, []
    while not done:
        obs, r, term, trunc, info = env.step(constant_velocity_plan(obs))
        rewards.append(r)
        done = term or trunc
    assert term and info["crashed"] and info["rewards"]["collision"] == 1.0
    assert rewards[-1] == pytest.approx(-10.0)
    assert all(0.0 <= x <= 1.1 for x in rewards[:-1])
    assert env.unwrapped.ground_truth.collisions, "the collision is in the log"


def test_mixture_respects_adversarial_probability():
    env = gym.make("focalad/adversarial-v0", config={**SHORT, "adversarial_probability": 0.0})
    assert {env.reset(seed=s)[1]["scenario"] for s in range(6)} == {"nominal"}
    env = gym.make("focalad/adversarial-v0", config={**SHORT, "adversarial_probability": 1.0,
                                                     "scenario_weights": {"merge": 1.0}})
    assert {env.reset(seed=s)[1]["scenario"] for s in range(4)} == {"merge"}


def test_curriculum_raises_the_adversarial_share_with_frames():
    env = gym.make("focalad/adversarial-v0", config={"duration": 1.0, "curriculum": {
        "start": 0.0, "end": 1.0, "ramp_frames": 40, "frames_done": 0}})
    scenarios = []
    for s in range(30):
        env.reset(seed=s)
        scenarios.append(env.unwrapped.scenario)
        env.step(np.tile([10.0, 0.0], 6))
        env.step(np.tile([10.0, 0.0], 6))
    assert env.unwrapped.adversarial_probability() == 1.0
    assert scenarios[0] == "nominal" and all(s != "nominal" for s in scenarios[21:])
    resumed = gym.make("focalad/adversarial-v0", config={"duration": 1.0, "curriculum": {
        "start": 0.0, "end": 1.0, "ramp_frames": 40, "frames_done": 20}})
    assert resumed.unwrapped.adversarial_probability() == pytest.approx(0.5)
    with pytest.raises(ValueError, match="curriculum.end"):
        gym.make("focalad/adversarial-v0", config={"curriculum": {"start": 0.0, "end": 2.0, "ramp_frames": 1,
                                                                  "frames_done": 0}})


def test_ego_status_acceleration_is_measured_not_the_controller_command():
    env = gym.make("focalad/sudden-brake-v0", config={"duration": 8.0, "difficulty": 1.0, "ego_driver": "expert"})
    obs, _ = env.reset(seed=0)
    prev_speed = obs["ego_status"][0]
    for _ in range(12):
        obs, *_ = env.step(np.zeros(12))
        measured = (obs["ego_status"][0] - prev_speed) / 0.5
        assert obs["ego_status"][1] == pytest.approx(measured, abs=1e-4)
        prev_speed = obs["ego_status"][0]


def test_detection_noise_jitters_drops_and_is_off_by_default():
    clean = gym.make("focalad/nominal-v0", config=SHORT)
    noisy = gym.make("focalad/nominal-v0", config={**SHORT, "detection_noise": {
        "enabled": True, "position_std": 0.5, "miss_probability": 0.3, "false_positives": 2.0}})
    obs_clean, _ = clean.reset(seed=4)
    obs_noisy, _ = noisy.reset(seed=4)
    assert np.array_equal(clean.reset(seed=4)[0]["agents"], obs_clean["agents"])  # no noise unless enabled
    both = obs_clean["agents_valid"].astype(bool) & obs_noisy["agents_valid"].astype(bool)
    jitter = np.abs(obs_noisy["agents"][..., :2] - obs_clean["agents"][..., :2])[both]
    assert 0.1 < jitter.mean() < 1.5
    dropped = obs_clean["agents_valid"].astype(bool) & ~obs_noisy["agents_valid"].astype(bool)
    assert dropped.sum() > 0
    np.testing.assert_array_equal(obs_noisy["ego_hist"], obs_clean["ego_hist"])  # the ego is never noised
