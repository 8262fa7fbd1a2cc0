"""PPO pieces: exact actor (PlanDistribution + PlanModeAction), ELAI value head, imitation prior, config.

Real numbers throughout: a tiny FocalAD, the real adversarial env through the transform, a torchrl Collector.
"""

from __future__ import annotations

import math

import gymnasium as gym
import pytest
import torch
from torchrl.collectors import Collector
from torchrl.envs import GymWrapper, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids)
from focalad_rl.algos.action_transform import PlanModeAction
from focalad_rl.algos.actor import LOG_PROB_KEY, make_actor_critic
from focalad_rl.algos.plan_distribution import (
    ACTION_DIM,
    WAYPOINT_DIM,
    PlanDistribution,
    plan_kl,
    waypoint_box,
)
from focalad_rl.algos.ppo_config import CurriculumConfig, PPOConfig
from focalad_rl.algos.prior import ImitationPrior, auxiliary_imitation_loss, kl_to_prior
from focalad_rl.algos.value_head import BASELINE_VALUE_KEYS, ELAI_VALUE_KEYS
from focalad_rl.config import ConfigError, load_config
from focalad_rl.model import FocalAD, ModelConfig
from focalad_rl.scene import empty_scene

TINY = {"hidden_dim": 16, "heads": 2, "encoder_layers": 1, "decoder_layers": 1}
FRAMES = 12


class RecordActions(gym.Wrapper):
    """Keeps a copy of every action the gymnasium env is stepped with: what the env executed."""

    def __init__(self, env):
        super().__init__(env)
        self.executed = []

    def step(self, action):
        self.executed.append(torch.as_tensor(action).clone())
        return self.env.step(action)


def tiny_actor_critic(use_elai: bool = True, seed: int = 0):
    torch.manual_seed(seed)
    model = FocalAD(ModelConfig(**TINY, use_elai=use_elai)).eval()  # eval: dropout off, ratio exactly 1
    return model, make_actor_critic(model, value_hidden_dim=32)


@pytest.fixture(scope="module")
def collected():
    """One Collector batch of FRAMES decisions from the real env, plus the actions the gym env received."""
    model, actor_critic = tiny_actor_critic()
    gym_env = RecordActions(gym.make("focalad/adversarial-v0", config={"duration": 3.0}))
    env = TransformedEnv(GymWrapper(gym_env), PlanModeAction(model.config.plan_modes))
    env.set_seed(0)
    policy = actor_critic.get_policy_operator()
    collector = Collector(env, policy, frames_per_batch=FRAMES, total_frames=FRAMES,
                          auto_register_policy_transforms=False)  # feed-forward policy: no InitTracker
    batch = next(iter(collector)).clone()
    collector.shutdown()
    return {"model": model, "actor_critic": actor_critic, "batch": batch, "executed": gym_env.executed}


def make_loss(actor_critic):
    policy, critic = actor_critic.get_policy_operator(), actor_critic.get_value_operator()
    loss = ClipPPOLoss(policy, critic, clip_epsilon=0.2, entropy_coeff=0.01, critic_coeff=0.5,
                       normalize_advantage=False)
    # deactivate_vmap: FocalAD's attention has no vmap batching rule on CPU (slow fallback)
    return loss, GAE(gamma=0.99, lmbda=0.95, value_network=critic, average_gae=False, deactivate_vmap=True)


def random_distribution(batch=(3,), modes=4, seed=0, log_std=None):
    g = torch.Generator().manual_seed(seed)
    plan = torch.rand(*batch, modes, WAYPOINT_DIM, generator=g) * 10 + 5  # well inside the box: no clamping
    logits = torch.randn(*batch, modes, generator=g)
    log_std = torch.randn(WAYPOINT_DIM, generator=g) * 0.3 - 1.0 if log_std is None else log_std
    return PlanDistribution(plan, logits, log_std)


# (a) the PPO ratio is exactly 1 with unchanged parameters
def test_ratio_is_one_on_collected_batch(collected):
    batch, actor_critic = collected["batch"], collected["actor_critic"]
    policy = actor_critic.get_policy_operator()
    assert batch.batch_size == torch.Size([FRAMES]) and batch["action"].shape == (FRAMES, ACTION_DIM)
    with torch.no_grad():
        new_log_prob = policy.get_dist(batch.copy()).log_prob(batch["action"])
    ratio = (new_log_prob - batch[LOG_PROB_KEY]).exp()
    assert (ratio - 1).abs().max() < 1e-5
    loss, gae = make_loss(actor_critic)
    data = batch.copy()
    with torch.no_grad():
        gae(data)
    out = loss(data)
    assert out["kl_approx"].abs() < 1e-6
    assert out["clip_fraction"].abs() < 1e-6


# (b) the stored action's first 12 entries are what the env executed
def test_stored_action_is_executed_action(collected):
    batch, executed = collected["batch"], collected["executed"]
    assert len(executed) == FRAMES
    executed = torch.stack(executed).to(torch.float32)
    assert torch.equal(batch["action"][:, :WAYPOINT_DIM], executed)
    mode = batch["action"][:, WAYPOINT_DIM]
    assert torch.equal(mode, mode.round()) and mode.min() >= 0 and mode.max() <= 5
    low, high = waypoint_box()
    assert (executed >= low).all() and (executed <= high).all()
    # sampled, not the deterministic mode: the waypoints differ from the chosen plan mode by the noise
    plan = batch["plan_loc"].gather(-2, mode.long()[:, None, None].expand(-1, 1, WAYPOINT_DIM)).squeeze(-2)
    assert (batch["action"][:, :WAYPOINT_DIM] - plan).abs().max() > 1e-3


# (c) log_prob by hand, entropy against Monte Carlo
def test_log_prob_matches_hand_computation():
    dist = random_distribution()
    action = dist.sample()
    for b in range(3):
        k = int(action[b, WAYPOINT_DIM])
        normal = torch.distributions.Normal(dist.plan[b, k], dist.log_std[b].exp())
        expected = torch.log_softmax(dist.logits[b], -1)[k] + normal.log_prob(action[b, :WAYPOINT_DIM]).sum()
        assert torch.allclose(dist.log_prob(action)[b], expected, atol=1e-5)
    # sample dims in front of the batch dims broadcast
    samples = dist.sample((5,))
    assert samples.shape == (5, 3, ACTION_DIM) and dist.log_prob(samples).shape == (5, 3)
    with pytest.raises(ValueError, match="plan mode index"):
        dist.log_prob(torch.cat([action[:, :WAYPOINT_DIM], torch.full((3, 1), 4.0)], -1))


def test_entropy_matches_monte_carlo():
    torch.manual_seed(1)
    dist = random_distribution(seed=1)
    samples = dist.sample((40_000,))
    log_prob = dist.log_prob(samples)
    estimate, stderr = -log_prob.mean(0), log_prob.std(0) / math.sqrt(samples.shape[0])
    assert ((estimate - dist.entropy()).abs() < 4 * stderr + 1e-3).all()


def test_mode_is_argmax_plan_and_clamped():
    plan = torch.zeros(1, 3, WAYPOINT_DIM)
    plan[0, 1, 0] = 500.0  # beyond X_RANGE: the action must be clamped into the env box
    dist = PlanDistribution(plan, torch.tensor([[0.0, 2.0, 1.0]]), torch.zeros(WAYPOINT_DIM))
    mode = dist.deterministic_sample
    assert mode[0, WAYPOINT_DIM] == 1 and mode[0, 0] == waypoint_box()[1][0]


def test_deterministic_exploration_gives_argmax_plan(collected):
    policy = collected["actor_critic"].get_policy_operator()
    scene = collected["batch"][:2].exclude("action", LOG_PROB_KEY, "next")
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        out = policy(scene.copy())
    best = out["plan_logits"].argmax(-1)
    assert torch.equal(out["action"][:, WAYPOINT_DIM].long(), best)
    assert torch.allclose(out["action"][:, :WAYPOINT_DIM], out["plan_loc"][torch.arange(2), best])


# (d) closed-form KL
def test_kl_zero_for_identical_and_matches_monte_carlo():
    p = random_distribution(seed=2)
    q = random_distribution(seed=2)
    assert plan_kl(p, q).abs().max() < 1e-6
    q = random_distribution(seed=3)
    kl = plan_kl(p, q)
    assert (kl > 0).all()
    assert torch.allclose(torch.distributions.kl_divergence(p, q), kl)
    torch.manual_seed(4)
    samples = p.sample((40_000,))
    ratio = p.log_prob(samples) - q.log_prob(samples)
    stderr = ratio.std(0) / math.sqrt(samples.shape[0])
    assert ((ratio.mean(0) - kl).abs() < 4 * stderr + 1e-3).all()


def test_prior_kl_is_zero_then_grows_after_an_update(collected):
    _, actor_critic = tiny_actor_critic()
    policy = actor_critic.get_policy_operator()
    prior = ImitationPrior(policy)
    batch = collected["batch"]
    kl = kl_to_prior(policy, prior, batch)
    assert kl.shape == (FRAMES,) and kl.abs().max() < 1e-6
    with torch.no_grad():
        for p in policy.parameters():
            p.add_(0.05 * torch.randn_like(p))
    kl = kl_to_prior(policy, prior, batch)
    assert (kl > 0).all() and kl.requires_grad
    assert not any(p.requires_grad for p in prior.policy.parameters())


def test_auxiliary_imitation_loss_is_weighted_and_differentiable():
    torch.manual_seed(0)
    model = FocalAD(ModelConfig(**TINY)).eval()
    batch = empty_scene((4,), with_data=True)
    batch["agents_valid"][:, :3] = True
    batch["agents_future_valid"][:, :3] = True
    batch["ego_future"] = torch.randn(4, 6, 3)
    batch["ego_future_valid"][:] = True
    out = auxiliary_imitation_loss(model, batch, coeff=0.5)
    assert torch.allclose(out["loss_imitation"], 0.5 * out["imitation_total"])
    out["loss_imitation"].backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in model.parameters())


# (e) the value head reads the ELAI features
def test_value_head_reads_elai_features(collected):
    critic_head = collected["actor_critic"].get_value_head()
    assert list(critic_head.in_keys) == list(ELAI_VALUE_KEYS) and critic_head.out_keys == ["state_value"]
    features = collected["batch"].select(*ELAI_VALUE_KEYS).clone()
    base = critic_head(features.copy())["state_value"]
    for key in ELAI_VALUE_KEYS:
        perturbed = features.copy()
        perturbed[key] = features[key] + 1.0
        assert (critic_head(perturbed)["state_value"] - base).abs().max() > 1e-6, key
    inputs = features.apply(lambda x: x.detach().requires_grad_(True))
    critic_head(inputs)["state_value"].sum().backward()
    for key in ELAI_VALUE_KEYS:
        assert inputs[key].grad.abs().sum() > 0, key


def test_baseline_value_head_also_reads_ego_feature():
    _, actor_critic = tiny_actor_critic(use_elai=False)
    assert list(actor_critic.get_value_head().in_keys) == list(BASELINE_VALUE_KEYS)


# (f) one GAE + ClipPPOLoss + Adam step
def test_ppo_step_changes_parameters_without_nan(collected):
    _, actor_critic = tiny_actor_critic()
    loss, gae = make_loss(actor_critic)
    data = collected["batch"].copy()
    with torch.no_grad():
        gae(data)
    assert torch.isfinite(data["advantage"]).all()
    optimizer = torch.optim.Adam(loss.parameters(), lr=1e-3)
    before = {name: p.detach().clone() for name, p in actor_critic.named_parameters()}
    out = loss(data)
    total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
    assert torch.isfinite(total)
    optimizer.zero_grad()
    total.backward()
    torch.nn.utils.clip_grad_norm_(loss.parameters(), 0.5)
    optimizer.step()
    changed = [n for n, p in actor_critic.named_parameters() if not torch.equal(before[n], p)]
    assert any("log_std" in n for n in changed) and any("model" in n for n in changed)
    assert any(n.startswith("module.2") for n in changed)  # the value MLP
    assert all(torch.isfinite(p).all() for p in actor_critic.parameters())


# transform, config
def test_plan_mode_action_widens_spec_and_refuses_wrong_width():
    transform = PlanModeAction(6)
    assert transform._inv_apply_transform(torch.arange(13.0)).tolist() == list(range(12))
    with pytest.raises(ValueError, match="13"):
        transform._inv_apply_transform(torch.zeros(12))


def test_ppo_config_bounds_and_schedules(tmp_path):
    config = load_config(PPOConfig)
    assert config.curriculum.adversarial_share(0.0) == pytest.approx(0.1)
    assert config.curriculum.adversarial_share(0.25) == pytest.approx(0.5)
    assert config.curriculum.adversarial_share(1.0) == pytest.approx(0.9)
    assert config.learning_rate(0.5) == pytest.approx(config.lr / 2)
    with pytest.raises(ConfigError, match="curriculum.end"):
        load_config(PPOConfig, overrides=["curriculum.end=1.0"])  # keeps >= 10 % nominal
    with pytest.raises(ConfigError, match="minibatch_size"):
        load_config(PPOConfig, overrides=["minibatch_size=1024"])
    assert CurriculumConfig(ramp_fraction=0.0).adversarial_share(0.0) == pytest.approx(0.9)
