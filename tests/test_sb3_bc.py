"""The SB3 baseline's behaviour-cloning warm start (algos/sb3_bc.py) on a tiny real dataset: the pairs are what
the wrappers see and do, the fit lowers the error, the clone is what PPO starts from and what the export holds,
and configs/sb3_bc.yaml trains where finetune_e2e.yaml trains."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.policies import ActorCriticPolicy

import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids)
from focalad_rl import scene as S
from focalad_rl.algos.ppo_config import CurriculumConfig
from focalad_rl.algos.sb3_baseline import SB3BaselineConfig, make_vec_env, train_sb3_baseline
from focalad_rl.algos.sb3_bc import LOG_STD_FLOOR, action_mse, clone_expert, load_expert_pairs
from focalad_rl.config import ConfigError, load_config
from focalad_rl.data import load_split
from focalad_rl.data.collect import collect, plan_jobs
from focalad_rl.data.config import CollectConfig
from focalad_rl.data.rollout import env_config
from focalad_rl.envs.actions import check_trajectory
from focalad_rl.envs.simple_plans import null_action
from focalad_rl.envs.wrappers import (
    FlattenScene,
    NormalisedTrajectory,
    normalised_to_waypoints,
    waypoints_to_normalised,
)
from focalad_rl.evaluation.policies import SB3Policy

COLLECT = ["nominal_train.episodes=2", "nominal_val.episodes=1", "adversarial_val.episodes=1",
           "adversarial_val.scenarios=[cut-in]", "episode_duration=8.0", "workers=1", "progress=false"]
CONFIGS = Path(__file__).resolve().parents[1] / "configs"
TINY_PPO = {"total_steps": 64, "n_envs": 2, "n_steps": 32, "batch_size": 32, "n_epochs": 1, "duration": 3.0,
            "evaluate": False}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("bc") / "tiny"
    config = load_config(CollectConfig, None, COLLECT)
    collect(config, root)
    return root, config


def fresh_policy(seed: int = 0) -> ActorCriticPolicy:
    """A fresh trajectory-variant MlpPolicy, as PPO builds it for the wrapped env."""
    torch.manual_seed(seed)
    env = NormalisedTrajectory(FlattenScene(gym.make("focalad/nominal-v0", config={"duration": 1.0})))
    return ActorCriticPolicy(env.observation_space, env.action_space, lambda _: 3e-4)


def test_the_inverse_action_map_round_trips():
    rng = np.random.default_rng(0)
    normalised = rng.uniform(-1, 1, size=(50, 12))
    np.testing.assert_allclose(waypoints_to_normalised(normalised_to_waypoints(normalised[0])), normalised[0],
                               atol=1e-5)
    waypoints = np.stack([normalised_to_waypoints(a) for a in normalised])
    np.testing.assert_allclose(waypoints_to_normalised(waypoints), normalised, atol=1e-5)  # batched too
    outside = normalised_to_waypoints(np.zeros(12)) + np.tile([200.0, -50.0], 6)
    assert np.array_equal(waypoints_to_normalised(outside).reshape(6, 2), np.tile([1.0, -1.0], (6, 1)))
    assert (np.abs(waypoints_to_normalised(outside, clip=False)) > 1).all()


def test_pairs_are_what_flatten_scene_gives_and_the_expert_plan_the_wrapper_executes(dataset):
    root, config = dataset
    pairs = load_expert_pairs(root, "nominal-train")
    scenes = load_split(root, "nominal-train")
    assert pairs.dropped == 0 and len(pairs) == scenes.batch_size[0]
    assert pairs.observations.shape == (len(pairs), FlattenScene(gym.make("focalad/nominal-v0")).observation_space
                                        .shape[0])
    # the same scenes, replayed: the flat vector FlattenScene hands the policy at steps 0 and 1 of episode 0
    job = next(j for j in plan_jobs(config) if j.split == "nominal-train" and j.episode == 0)
    env = FlattenScene(gym.make(S.env_id(job.scenario), config=env_config(job)))
    flat = [env.reset(seed=job.seed)[0], env.step(null_action())[0]]
    for step, expected in enumerate(flat):
        row = int(((scenes["meta", "seed"] == job.seed) & (scenes["meta", "step"] == step)).nonzero().item())
        np.testing.assert_array_equal(pairs.observations[row], expected)
    # the target, mapped back by NormalisedTrajectory's own function, is the expert's plan
    plan = scenes["ego_future"][..., :2].reshape(-1, 12).numpy()
    np.testing.assert_allclose(np.stack([normalised_to_waypoints(a) for a in pairs.actions]), plan, atol=2e-3)


def test_cloning_lowers_the_action_mean_error_and_sets_log_std(dataset):
    root, _ = dataset
    train, val = load_expert_pairs(root, "nominal-train"), load_expert_pairs(root, "nominal-val")
    policy = fresh_policy()
    before = action_mse(policy, train)
    metrics = clone_expert(policy, train, val, epochs=30, batch_size=4, lr=1e-3, seed=0)
    assert metrics["before"]["train_mse"] == pytest.approx(before)
    assert metrics["after"]["train_mse"] == pytest.approx(action_mse(policy, train))
    assert metrics["after"]["train_mse"] < 0.5 * before
    assert [e["epoch"] for e in metrics["epochs"]] == list(range(1, 31))
    assert all("val_mse" in e for e in metrics["epochs"]) and metrics["val_samples"] == len(val)
    with torch.no_grad():  # log σ: the residual RMS per dim of the fitted mean, floored
        mean = policy.get_distribution(torch.from_numpy(train.observations)).distribution.mean
        rms = ((mean - torch.from_numpy(train.actions)) ** 2).mean(0).sqrt()
    np.testing.assert_allclose(policy.log_std.detach().numpy(), torch.log(rms).clamp_min(LOG_STD_FLOOR).numpy(),
                               rtol=1e-4, atol=1e-4)
    critic = fresh_policy()
    assert all(torch.equal(a, b) for a, b in zip(policy.mlp_extractor.value_net.parameters(),
                                                 critic.mlp_extractor.value_net.parameters(), strict=True))
    clone_expert(policy, train, None, epochs=1, batch_size=8, lr=1e-3, seed=0, log_std=-1.5)
    assert torch.equal(policy.log_std.detach(), torch.full((12,), -1.5))


def test_bc_with_the_discrete_variant_is_a_one_line_config_error():
    with pytest.raises(ConfigError) as err:
        load_config(SB3BaselineConfig, CONFIGS / "sb3_bc.yaml", ["variant=discrete"])
    assert "bc_data needs variant=trajectory" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(ConfigError, match="total_steps=0 trains nothing without bc_data"):
        SB3BaselineConfig(total_steps=0)


def test_a_missing_dataset_names_bc_data(tmp_path):
    with pytest.raises(ConfigError, match=r"bc_data='.*nowhere', split 'nominal-train'.*no manifest"):
        train_sb3_baseline(SB3BaselineConfig(bc_data=str(tmp_path / "nowhere"), **TINY_PPO), tmp_path / "run")


def test_the_export_holds_the_clone_and_still_acts_after_ppo(dataset, tmp_path):
    root, _ = dataset
    train = load_expert_pairs(root, "nominal-train")
    clone_only = {**TINY_PPO, "total_steps": 0}
    metrics = train_sb3_baseline(SB3BaselineConfig(bc_data=str(root), bc_epochs=3, **clone_only), tmp_path / "bc")
    assert metrics["timesteps"] == 0 and len(metrics["bc"]["epochs"]) == 3
    exported = SB3Policy(tmp_path / "bc")
    assert action_mse(exported.model, train) == pytest.approx(metrics["bc"]["after"]["train_mse"], rel=1e-5)

    config = SB3BaselineConfig(bc_data=str(root), bc_epochs=3, curriculum=CurriculumConfig(0.2, 0.8, 0.5),
                                **TINY_PPO)
    metrics = train_sb3_baseline(config, tmp_path / "ppo")
    assert metrics["timesteps"] >= 64 and metrics["bc"]["after"]["train_mse"] < metrics["bc"]["before"]["train_mse"]
    policy = SB3Policy(tmp_path / "ppo")
    env = gym.make("focalad/cut-in-v0", config={"duration": 2.0})
    obs, _ = env.reset(seed=3)
    for _ in range(2):
        action = policy.act(obs)
        check_trajectory(action)
        obs, *_ = env.step(action)


def test_the_curriculum_reaches_every_training_env_as_finetune_slices_it():
    config = SB3BaselineConfig(curriculum=CurriculumConfig(0.1, 0.9, 0.5), total_steps=1000, n_envs=2)
    vec = make_vec_env(config)
    try:
        for env in vec.envs:
            assert env.unwrapped.config["curriculum"] == {"start": 0.1, "end": 0.9, "ramp_frames": 250,
                                                          "frames_done": 0}
    finally:
        vec.close()


def test_sb3_bc_yaml_trains_where_finetune_e2e_trains():
    from focalad_rl.algos.finetune import FinetuneConfig

    sb3 = load_config(SB3BaselineConfig, CONFIGS / "sb3_bc.yaml")
    e2e = load_config(FinetuneConfig, CONFIGS / "finetune_e2e.yaml")
    assert (sb3.env_id, sb3.difficulty, sb3.duration, sb3.env) == (e2e.env_id, e2e.difficulty, e2e.duration,
                                                                    e2e.env)
    assert (sb3.total_steps, sb3.n_envs, sb3.curriculum) == (e2e.ppo.total_frames, e2e.ppo.num_envs,
                                                             e2e.ppo.curriculum)
    assert sb3.variant == "trajectory" and sb3.bc_data == e2e.anchor_data
    assert sb3.bc_train_split == e2e.anchor_split


def test_a_dotted_override_sets_one_key_of_the_optional_curriculum():
    ramped = load_config(SB3BaselineConfig, CONFIGS / "sb3_bc.yaml", ["curriculum.start=0.2"])
    assert ramped.curriculum == CurriculumConfig(0.2, 0.9, 0.5)  # the file's other keys kept
    fixed = load_config(SB3BaselineConfig, CONFIGS / "sb3_baseline.yaml", ["curriculum.end=0.5"])
    assert fixed.curriculum == CurriculumConfig(end=0.5)  # null in the file: the others from the defaults
    assert load_config(SB3BaselineConfig, CONFIGS / "sb3_bc.yaml", ["curriculum=null"]).curriculum is None
    with pytest.raises(ConfigError, match=r"'curriculum\.start' = 0\.95 is out of range"):
        load_config(SB3BaselineConfig, CONFIGS / "sb3_bc.yaml", ["curriculum.start=0.95"])
