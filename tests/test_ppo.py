"""The PPO actor-critic in the real env (algos/actor.py through a torchrl Collector), and the configs.

Real numbers throughout: a tiny FocalAD, the fine-tuning env (``FinetuneEnvFactory``), the collection policy.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import TINY
from torchrl.collectors import Collector

import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids)
from focalad_rl import scene as S
from focalad_rl.algos.actor import (
    ACTION_KEY,
    CACHED_KEYS,
    CHOICE_KEY,
    LOG_PROB_KEY,
    SCENE_KEYS,
    collection_policy,
    make_actor_critic,
)
from focalad_rl.algos.finetune import FinetuneConfig
from focalad_rl.algos.finetune_env import FinetuneEnvFactory, env_factories
from focalad_rl.algos.ppo_config import CurriculumConfig, PPOConfig
from focalad_rl.algos.ppo_update import UpdateInputs, ppo_update
from focalad_rl.algos.prior import RefinementPrior
from focalad_rl.algos.training_run import FaultCounter
from focalad_rl.config import ConfigError, load_config
from focalad_rl.envs.tracker import STAND_DISPLACEMENT
from focalad_rl.model import FocalAD
from focalad_rl.model.head_spec import HeadSpec
from focalad_rl.model.refinement import FEATURE_KEYS, GAP_KEY, LANE_KEY, LANE_WIDTH, safe_lanes

FRAMES = 12


def tiny_actor_critic(use_elai: bool = True, seed: int = 0, dims=("acceleration",), lane_change: bool = False,
                      lane_change_logit: float = -3.0):
    torch.manual_seed(seed)
    model = FocalAD(dataclasses.replace(TINY, use_elai=use_elai))
    return make_actor_critic(model, HeadSpec(refinement=list(dims), hidden_dim=32, lane_change=lane_change,
                                             lane_change_logit=lane_change_logit), value_hidden_dim=32)


@pytest.fixture(scope="module")
def collected():
    """One Collector batch of FRAMES decisions from the fine-tuning env, plus the actions the gym env received.

    The head changes lanes too (its lane logit raised so changes are sampled) with the categorical draw held
    over 2 decisions: the ratio must stay exact through the lane mask and the held Gumbel noise."""
    actor_critic = tiny_actor_critic(dims=("acceleration", "lateral_offset"), lane_change=True,
                                     lane_change_logit=0.0)
    env = FinetuneEnvFactory("focalad/adversarial-v0", {"duration": 3.0})()
    gym_env, executed = env.base_env._env, []
    step = gym_env.step
    gym_env.step = lambda action: (executed.append(np.array(action, copy=True)), step(action))[1]
    env.set_seed(0)
    collector = Collector(env, collection_policy(actor_critic, hold_mode_decisions=2), frames_per_batch=FRAMES,
                          total_frames=FRAMES,
                          auto_register_policy_transforms=False)  # feed-forward policy: no InitTracker
    batch = next(iter(collector)).clone()
    collector.shutdown()
    return {"actor_critic": actor_critic, "batch": batch, "executed": executed}


def test_ratio_is_one_on_the_collected_batch(collected):
    batch, ac = collected["batch"], collected["actor_critic"]
    assert batch.batch_size == (FRAMES,) and batch[CHOICE_KEY].shape == (FRAMES, 3)
    with torch.no_grad():
        log_prob = ac.distribution(batch).log_prob(batch[CHOICE_KEY])  # from the cached keys, as the update does
    torch.testing.assert_close(log_prob, batch[LOG_PROB_KEY], atol=1e-5, rtol=0)
    # the cache is what the frozen backbone gives for the stored scenes (no dropout, no drift)
    again = ac.backbone(batch.select(*SCENE_KEYS))
    for key in CACHED_KEYS:
        torch.testing.assert_close(again[key], batch[key], atol=1e-5, rtol=1e-5)


def test_the_lane_safety_mask_keeps_the_ratio_exact_through_a_real_collection_and_update():
    """A head with the hand-written lane mask (``lane_safety``) in a real Collector batch and a real update: the
    mask reads the gaps cached at collection, so the update scores the stored choice with the same mask, and no
    sampled change goes into a lane the mask closed."""
    torch.manual_seed(0)
    spec = HeadSpec(hidden_dim=32, lane_change=True, lane_change_logit=0.0, gap_features=True, lane_safety=True)
    ac = make_actor_critic(FocalAD(TINY), spec, value_hidden_dim=32)
    env = FinetuneEnvFactory("focalad/blind-spot-v0", {"duration": 3.0, "difficulty": 1.0})()
    env.set_seed(3)
    collector = Collector(env, collection_policy(ac, hold_mode_decisions=2), frames_per_batch=FRAMES,
                          total_frames=FRAMES, auto_register_policy_transforms=False)
    batch = next(iter(collector)).clone()
    collector.shutdown()
    allowed = batch[LANE_KEY].bool() & safe_lanes(batch[GAP_KEY])
    assert not allowed.all(), "the episode should close some lane change (the blind-spot car)"
    lanes = batch[CHOICE_KEY][:, 0].long() % 3
    assert allowed[torch.arange(FRAMES), lanes].all()
    with torch.no_grad():
        torch.testing.assert_close(ac.distribution(batch).log_prob(batch[CHOICE_KEY]), batch[LOG_PROB_KEY],
                                   atol=1e-5, rtol=0)
    batch["advantage"], batch["value_target"] = torch.randn(FRAMES), torch.randn(FRAMES)
    ppo = PPOConfig(minibatch_size=FRAMES, frames_per_batch=FRAMES, total_frames=FRAMES)
    optimizer = torch.optim.Adam(ac.parameters(), lr=1e-3)
    faults = FaultCounter("test", 10, Path("/nonexistent/last"))
    stats = ppo_update(UpdateInputs(batch, ac, RefinementPrior(ac.refinement), optimizer, ppo, 0.01, faults))
    assert stats["gradient_steps"] == 1.0 and stats["first_ratio_max_dev"] < 1e-5


def test_stored_action_is_what_the_env_executed(collected):
    batch, ac = collected["batch"], collected["actor_critic"]
    executed = torch.as_tensor(np.stack(collected["executed"]))
    assert executed.shape == (FRAMES, 12)
    torch.testing.assert_close(batch[ACTION_KEY], executed.to(torch.float32), atol=0, rtol=0)
    # and it is the choice applied to the cached plan: the waypoints carry no randomness of their own
    torch.testing.assert_close(batch[ACTION_KEY], ac.refinement.waypoints(batch["plan_traj"], batch[CHOICE_KEY]))
    mode = batch[CHOICE_KEY][:, 0]
    assert torch.equal(mode, mode.round()) and mode.min() >= 0 and mode.max() < 6 * 3  # (mode, lane) pairs
    lanes = mode.long() % 3
    assert batch[LANE_KEY][torch.arange(FRAMES), lanes].all()  # never a lane the map does not have
    accel, lateral = batch[CHOICE_KEY][:, 1], batch[CHOICE_KEY][:, 2]
    assert accel.std() > 0.3 and lateral.std() > 0.05  # sampled around the zero mean with σ 1 and 0.2
    assert (accel >= -12).all() and (accel <= 3).all() and (lateral.abs() <= 4).all()


def _drive(choice: list[float], decisions: int = 4, seed: int = 500_123, lane_change: bool = False):
    """Ego speed and position after ``decisions`` steps of executing ``choice`` on the tiny model's plan."""
    ac = tiny_actor_critic(lane_change=lane_change)
    env = gym.make("focalad/nominal-v0", config={"duration": 5.0})
    obs, _ = env.reset(seed=seed)
    for _ in range(decisions):
        scene = S.scene_from_observation(obs).unsqueeze(0)
        cached = ac.backbone(scene)
        action = ac.refinement.waypoints(cached["plan_traj"], torch.tensor([choice]))[0]
        obs, _, terminated, truncated, _ = env.step(action.numpy())
        assert not (terminated or truncated)
    ego = env.unwrapped.vehicle
    return float(ego.speed), np.array(ego.position, dtype=float)


def test_the_executed_acceleration_changes_the_simulator():
    push, push_again, brake = _drive([0.0, 3.0]), _drive([0.0, 3.0]), _drive([0.0, -6.0])
    assert push[0] == push_again[0] and np.array_equal(push[1], push_again[1])  # same choice: same state
    assert push[0] - brake[0] > 1.0, (push[0], brake[0])  # m/s after 2 s
    assert push[1][0] > brake[1][0]


def test_waypoints_past_the_first_second_reach_the_simulator_only_through_the_stop_rule():
    # the refinement is held after 1 s (refinement.EXECUTED_HORIZON); a refinement kept for the whole 3 s, as
    # the first fine-tuned checkpoints planned it, differs only in waypoints 2-5. The tracker follows waypoints
    # 0 and 1 and reads the plan's end only to decide "stop here" (tracker.STAND_DISPLACEMENT): a brake that
    # does not stop the 3 s plan drives identically
    ac = tiny_actor_critic()
    times = torch.arange(1, 7) * S.POLICY_DT

    def held_for_3s(plan, acceleration):
        x = torch.cummax((plan[:, 0] + 0.5 * acceleration * times**2).clamp_min(0.0), 0).values
        return torch.stack([x, plan[:, 1]], -1).flatten()

    states = []
    for held in (True, False):
        env = gym.make("focalad/cut-in-v0", config={"duration": 5.0, "difficulty": 1.0})
        obs, _ = env.reset(seed=500_321)
        for _ in range(6):
            plan = ac.backbone(S.scene_from_observation(obs).unsqueeze(0))["plan_traj"][0, 0]  # [6, 2]
            waypoints = ac.refinement.waypoints(plan[None, None], torch.tensor([[0.0, -4.0]]))[0]
            old = held_for_3s(plan, -4.0)
            assert torch.equal(waypoints[:4], old[:4]) and not torch.equal(waypoints[4:], old[4:])
            assert old[10] > STAND_DISPLACEMENT  # the 3 s plan does not stop: the stop rule stays out
            obs, *_ = env.step((waypoints if held else old).numpy())
        ego = env.unwrapped.vehicle
        states.append((float(ego.speed), tuple(ego.position), float(ego.heading)))
    assert states[0] == states[1]
    # the exception, at crawling speed: braking 1.5 m/s² from a 1 m/s plan ends the 3 s plan 0.31 m ahead (the
    # tracker's stop rule: brake to a standstill) but the held one 2.25 m ahead (follow waypoints 0 and 1, creep)
    plan = torch.stack([1.0 * times, torch.zeros(6)], -1)
    held = ac.refinement.waypoints(plan[None, None], torch.tensor([[0.0, -1.5]]))[0]
    assert held_for_3s(plan, -1.5)[10] < STAND_DISPLACEMENT < held[10]


def test_a_lane_change_held_for_one_second_takes_the_ego_one_lane_over():
    # a lane-following tiny model (its fresh residuals are small: it plans "keep speed, keep lane")
    torch.manual_seed(0)
    model = FocalAD(dataclasses.replace(TINY, lane_prior=True))
    ac = make_actor_critic(model, HeadSpec(hidden_dim=32, lane_change=True), value_hidden_dim=32)
    lateral = {}
    for name, index in (("keep", 0), ("left", 1), ("right", 2)):  # choice index = mode 0 · 3 + lane
        env = gym.make("focalad/nominal-v0", config={"duration": 8.0})
        obs, _ = env.reset(seed=500_122)  # the ego starts in a middle lane: both changes exist
        start = float(env.unwrapped.vehicle.position[1])
        for decision in range(8):  # the change for 2 decisions (1 s), then keep for 3 s
            cached = ac.backbone(S.scene_from_observation(obs).unsqueeze(0))
            if decision == 0:
                assert cached[LANE_KEY][0].tolist() == [True, True, True]
            choice = torch.tensor([[index if decision < 2 else 0, 0.0]])
            obs, _, terminated, truncated, _ = env.step(ac.refinement.waypoints(cached["plan_traj"], choice)[0].numpy())
            assert not (terminated or truncated), (name, decision)
        lateral[name] = float(env.unwrapped.vehicle.position[1]) - start  # world y points to the right
    assert abs(lateral["keep"]) < 0.2
    assert lateral["left"] == pytest.approx(-LANE_WIDTH, abs=1.0) and lateral["right"] == pytest.approx(LANE_WIDTH, abs=1.0)


def test_value_head_reads_every_feature(collected):
    ac, batch = collected["actor_critic"], collected["batch"]
    features = {k: batch[k].clone() for k in FEATURE_KEYS}
    with torch.no_grad():
        base = ac.value(features)
        assert base.shape == (FRAMES,) and base.std() > 0
        for key in FEATURE_KEYS:
            moved = ac.value({**features, key: features[key] + 1.0})
            assert (moved - base).abs().max() > 1e-4, key


def test_baseline_without_elai_still_gets_a_state_dependent_value():
    ac = tiny_actor_critic(use_elai=False)
    scene = S.empty_scene((4,))
    scene["ego_status"] = torch.randn(4, S.EGO_STATUS_FEATURES)
    scene["ego_hist"] = torch.randn(*scene["ego_hist"].shape)
    cached = ac.backbone(scene)
    for key in ("h_ego_prime", "c_ego", "topk_aggregate"):
        assert cached[key].abs().max() == 0, key  # the no-ELAI model writes zeros there
    with torch.no_grad():
        assert ac.value(cached).std() > 0  # ego_feature keeps the critic from being a constant


# ---------------------------------------------------------------- configs


def test_ppo_config_bounds_and_schedules():
    config = load_config(PPOConfig)
    assert config.curriculum.adversarial_share(0.0) == pytest.approx(0.1)
    assert config.curriculum.adversarial_share(0.25) == pytest.approx(0.5)
    assert config.curriculum.adversarial_share(1.0) == pytest.approx(0.9)
    assert config.learning_rate(0.5) == pytest.approx(config.lr / 2)
    assert config.learning_rate(0.25, base=1e-3) == pytest.approx(7.5e-4)  # each group from its own base
    assert load_config(PPOConfig, overrides=["lr_schedule=constant"]).learning_rate(0.9, base=2e-3) == 2e-3
    assert HeadSpec(refinement=["lateral_offset", "acceleration"], lateral_std=0.3).init_std() == [0.3, 1.0]
    with pytest.raises(ConfigError, match="curriculum.end"):
        load_config(PPOConfig, overrides=["curriculum.end=1.0"])  # keeps >= 10 % nominal
    with pytest.raises(ConfigError, match="minibatch_size"):
        load_config(PPOConfig, overrides=["minibatch_size=8192"])
    with pytest.raises(ConfigError, match="refinement"):
        load_config(PPOConfig, overrides=["head.refinement=[acceleration, acceleration]"])
    with pytest.raises(ConfigError, match="refinement"):
        load_config(PPOConfig, overrides=["head.refinement=[jerk]"])
    with pytest.raises(ConfigError, match="train"):
        load_config(PPOConfig, overrides=["head.train=[all, elai]"])
    with pytest.raises(ConfigError, match="train"):
        load_config(PPOConfig, overrides=["head.train=[decoder]"])
    assert HeadSpec(train=["all"], action="executed").trained_backbone_parts() == ("encoder", "elai", "planner")
    assert HeadSpec(train=["planner", "head"], action="executed").trained_parts() == ("head", "planner")
    assert CurriculumConfig(ramp_fraction=0.0).adversarial_share(0.0) == pytest.approx(0.9)


def test_finetune_env_section_is_validated_by_the_env_layer():
    config = load_config(FinetuneConfig, overrides=["env={reward: {collision: 50.0}}", "difficulty=0.7"])
    assert config.env_config() == {"reward": {"collision": 50.0}, "difficulty": 0.7, "duration": 15.0}
    with pytest.raises(ConfigError, match=r"finetune: env: env config 'reward\.colision' is unknown"):
        FinetuneConfig(env={"reward": {"colision": 50.0}})
    with pytest.raises(ConfigError, match="reward.collision' = -1.0 is out of range"):
        FinetuneConfig(env={"reward": {"collision": -1.0}})
    for own in ("difficulty", "duration", "curriculum"):
        with pytest.raises(ConfigError, match=f"env.{own} is set by the finetune section itself"):
            FinetuneConfig(env={own: 0.5})
    shipped = load_config(FinetuneConfig, "configs/finetune.yaml")
    assert shipped.ppo.frames_per_batch >= 4096 and shipped.env["scenario_weights"]["cut-in"] == 2.0


def test_difficulties_give_each_training_env_its_own_difficulty():
    config = load_config(FinetuneConfig, overrides=["difficulties=[0.5, 1.0]", "difficulty=1.0"])
    factories = env_factories(config.env_id, config.env_config(), 4, None, 0, 4096, config.difficulties)
    envs = [factory() for factory in factories]
    assert [env.base_env._env.unwrapped.config["difficulty"] for env in envs] == [0.5, 1.0, 0.5, 1.0]
    plain = env_factories(config.env_id, config.env_config(), 2, None, 0, 4096)
    assert [f().base_env._env.unwrapped.config["difficulty"] for f in plain] == [1.0, 1.0]
    lane = load_config(FinetuneConfig, "configs/finetune_lane.yaml")
    assert lane.ppo.head.lane_change and lane.ppo.hold_mode_decisions == 2 and lane.difficulties == []
    anchored = load_config(FinetuneConfig, "configs/finetune_lane_anchor.yaml")
    assert anchored.ppo.head.gap_features and anchored.ppo.anchor_coeff > 0 and anchored.anchor_split == "nominal-train"
    pooled = load_config(FinetuneConfig, "configs/finetune_lane_anchor_pool.yaml")
    assert pooled.pool.enabled and pooled.ppo == anchored.ppo and pooled.env == anchored.env
    shipped = load_config(FinetuneConfig, "configs/finetune_safe.yaml")  # the recipe of focalad-highway-ppo
    readings = {"cut_in_features": True, "reach_features": True, "lane_safety": True}
    assert shipped.ppo == dataclasses.replace(pooled.ppo, head=dataclasses.replace(pooled.ppo.head, **readings))
    assert shipped.pool == pooled.pool
    scene = load_config(FinetuneConfig, "configs/finetune_scene.yaml")  # the same recipe, reading only FocalAD
    assert scene.ppo.head.scene_only() and scene.ppo.head.lane_change and scene.pool.background
    assert dataclasses.replace(scene.pool, background=False) == shipped.pool
    assert dataclasses.replace(scene.ppo, head=shipped.ppo.head) == shipped.ppo and scene.ppo.head.action == "executed"
    e2e = load_config(FinetuneConfig, "configs/finetune_e2e.yaml")  # ... and FocalAD itself learning
    assert e2e.ppo.head.trained_backbone_parts() == ("encoder", "elai", "planner") and e2e.ppo.bc_coeff > 0
    assert dataclasses.replace(e2e.ppo.head, train=["head"]) == scene.ppo.head and e2e.env == scene.env
    for bad in (1.5, -0.1, "hard", True):
        with pytest.raises(ConfigError, match=f"difficulties: {bad!r} is not a difficulty"):
            FinetuneConfig(difficulties=[0.5, bad])


def test_held_noise_lasts_hold_decisions_and_is_redrawn_at_multiples_of_the_step_count():
    actor_critic = tiny_actor_critic()
    policy = collection_policy(actor_critic, hold_decisions=3).module
    env = FinetuneEnvFactory("focalad/nominal-v0", {"duration": 5.0})()
    env.set_seed(0)
    td = env.reset()
    noises = []
    for step in range(7):
        scene = [td[k].unsqueeze(0).repeat(2, *[1] * td[k].dim()) for k in SCENE_KEYS]  # two envs, same scene
        counts = torch.tensor([[step], [step + 1]])  # the second env is one decision ahead
        *_, choice, log_prob, _ = policy(*scene, counts)
        cached = actor_critic.backbone(dict(zip(SCENE_KEYS, scene, strict=True)))
        dist = actor_critic.distribution(cached)
        noises.append((choice[:, 1] - dist.mean[:, 0]) / dist.log_std.exp()[0])
        assert torch.allclose(dist.log_prob(choice), log_prob, atol=1e-5)  # the ratio stays 1
    noises = torch.stack(noises)  # [step, env]
    # env 0 redraws at steps 0, 3, 6; env 1 (count = step + 1) at steps 2, 5
    for env_index, redraws in ((0, {3, 6}), (1, {2, 5})):
        for step in range(1, 7):
            same = torch.isclose(noises[step, env_index], noises[step - 1, env_index], atol=1e-5)
            assert bool(same) == (step not in redraws), (env_index, step)


def test_the_shipped_recipe_resolves_to_what_the_shipped_checkpoint_was_trained_with():
    """configs/finetune_safe.yaml (an overlay chain) against pretrained/focalad-highway-ppo's own meta: the same head,
    seed, env and frames."""
    meta = json.loads(Path("pretrained/focalad-highway-ppo/config.json").read_text())["meta"]
    shipped = load_config(FinetuneConfig, "configs/finetune_safe.yaml")
    assert shipped.ppo.head.architecture() == HeadSpec.from_meta(meta).architecture()
    assert (shipped.ppo.seed, shipped.ppo.total_frames, shipped.env_id) == (meta["seed"], meta["frames"],
                                                                            meta["env_id"])
    assert shipped.ppo.head.trained_parts() == ("head",) and meta["init"] == "pretrained/focalad-highway"
