"""One PPO update (algos/ppo_update.py) and its parts (prior.py, return_scale.py, training_run.py) on synthetic
batches of cached backbone outputs: no simulator, real numbers."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import TINY
from tensordict import TensorDict

from focalad_rl.algos import anchor as anchor_module
from focalad_rl.algos.actor import CACHED_KEYS, CHOICE_KEY, LOG_PROB_KEY, make_actor_critic
from focalad_rl.algos.ppo_config import PPOConfig
from focalad_rl.algos.ppo_update import UpdateInputs, estimate_advantages, explained_variance, ppo_update
from focalad_rl.algos.prior import AdaptiveKLCoefficient, RefinementPrior
from focalad_rl.algos.return_scale import ReturnScale
from focalad_rl.algos.training_run import FaultCounter
from focalad_rl.config import ConfigError
from focalad_rl.model import FocalAD
from focalad_rl.model.head_spec import HeadSpec
from focalad_rl.model.refinement import CUT_IN_KEY, FEATURE_KEYS, GAP_KEY, LANE_KEY, REACH_KEY
from focalad_rl.scene import empty_scene


def tiny_actor_critic(seed: int = 0, dims=("acceleration",)):
    torch.manual_seed(seed)
    model = FocalAD(TINY).eval()
    return make_actor_critic(model, HeadSpec(refinement=list(dims), hidden_dim=32), value_hidden_dim=32)


def cached_outputs(shape: tuple[int, ...], modes: int = 6, dim: int = 16, seed: int = 0) -> dict:
    """Backbone outputs of ``shape`` scenes, made up (the update only reads them)."""
    g = torch.Generator().manual_seed(seed)
    plan = torch.rand(*shape, modes, 6, 2, generator=g) * 5
    plan[..., 0] = (plan[..., 0] + 2.0).cumsum(-1)
    out = {"plan_traj": plan, "plan_logits": torch.randn(*shape, modes, generator=g)}
    out.update({k: torch.randn(*shape, dim, generator=g) for k in FEATURE_KEYS})
    return out


def synthetic_batch(actor_critic, n: int = 256, seed: int = 0) -> TensorDict:
    """[n] scenes with choices sampled from the current head, their log-probs, advantages and value targets."""
    batch = TensorDict(cached_outputs((n,), seed=seed), batch_size=[n])
    with torch.no_grad():
        dist = actor_critic.distribution(batch)
        choice = dist.sample(torch.Generator().manual_seed(seed))
        batch[CHOICE_KEY], batch[LOG_PROB_KEY] = choice, dist.log_prob(choice)
    g = torch.Generator().manual_seed(seed + 1)
    batch["advantage"] = torch.randn(n, generator=g)
    batch["value_target"] = torch.randn(n, generator=g)
    return batch


def inputs(actor_critic, batch, ppo: PPOConfig, lr: float = 1e-3, **kwargs) -> UpdateInputs:
    optimizer = torch.optim.Adam(actor_critic.parameters(), lr=lr)
    faults = FaultCounter("test", kwargs.pop("max_bad", 100), Path("/nonexistent/last"))
    return UpdateInputs(batch, actor_critic, RefinementPrior(actor_critic.refinement), optimizer, ppo,
                        kwargs.pop("kl_coeff", 0.01), faults, **kwargs)


def grad_norm(params) -> float:
    return float(torch.sqrt(sum(p.grad.square().sum() for p in params if p.grad is not None)))


# ---------------------------------------------------------------- clipping, the critic, the loss guard


def test_actor_and_critic_gradients_are_clipped_separately():
    """A huge critic loss is clipped on its own: it does not shrink the actor's step (one shared norm did)."""
    ppo = PPOConfig(minibatch_size=128, frames_per_batch=128, total_frames=128, max_grad_norm_actor=1e-3,
                    max_grad_norm_critic=0.5)
    results = []
    for scale in (1.0, 1e4):
        ac = tiny_actor_critic()
        batch = synthetic_batch(ac, n=128)
        batch["value_target"] = batch["value_target"] * scale
        stats = ppo_update(inputs(ac, batch, ppo, lr=0.0))  # lr 0: the grads stay what the step saw
        actor = [p for p in ac.refinement.parameters() if p.grad is not None]
        critic = list(ac.value_head.parameters())
        results.append((stats, [p.grad.clone() for p in actor], grad_norm(actor), grad_norm(critic)))
    (normal, actor_normal, norm_actor, norm_critic), (huge, actor_huge, norm_actor_huge, norm_critic_huge) = results
    assert normal["gradient_steps"] == huge["gradient_steps"] == 1.0
    assert huge["grad_norm_critic"] > 100 * normal["grad_norm_critic"] and huge["grad_norm_critic"] > 100
    assert norm_critic <= 0.5 + 1e-6 and norm_critic_huge == pytest.approx(0.5, rel=1e-4)
    assert normal["grad_norm_actor"] > 1e-3  # the actor was clipped too, to its own norm
    assert norm_actor == pytest.approx(1e-3, rel=1e-4) and norm_actor_huge == pytest.approx(1e-3, rel=1e-4)
    assert huge["grad_norm_actor"] == pytest.approx(normal["grad_norm_actor"], rel=1e-5)
    for a, b in zip(actor_normal, actor_huge, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-9)


def test_the_critic_learns_a_function_of_the_cached_features():
    ac = tiny_actor_critic()
    batch = synthetic_batch(ac, n=1024)
    g = torch.Generator().manual_seed(7)
    w = [torch.randn(16, generator=g) / 4 for _ in FEATURE_KEYS]
    batch["value_target"] = 2.0 * torch.tanh(sum(batch[k] @ wk for k, wk in zip(FEATURE_KEYS, w))) + 0.5
    with torch.no_grad():
        batch["state_value"] = ac.value(batch)
    before = explained_variance(batch)
    actor_before = [p.detach().clone() for p in ac.refinement.parameters()]
    ppo = PPOConfig(minibatch_size=128, frames_per_batch=1024, total_frames=1024)
    update = inputs(ac, batch, ppo, lr=3e-3, train_actor=False, epochs=10)
    for _ in range(3):
        stats = ppo_update(update)
    with torch.no_grad():
        batch["state_value"] = ac.value(batch)
    after = explained_variance(batch)
    assert before < 0.1 and after > 0.5, (before, after)
    assert stats["gradient_steps"] == 80 and "loss_policy" not in stats
    assert all(torch.equal(a, p) for a, p in zip(actor_before, ac.refinement.parameters()))  # warm-up: critic only


def test_a_policy_step_moves_the_head_toward_positive_advantages():
    ac = tiny_actor_critic()
    batch = synthetic_batch(ac, n=256)
    accel = batch[CHOICE_KEY][:, 1]
    batch["advantage"] = accel.clone()  # harder acceleration paid: the mean acceleration must rise
    ppo = PPOConfig(minibatch_size=64, frames_per_batch=256, total_frames=256, kl_coeff=0.0)
    stats = ppo_update(inputs(ac, batch, ppo, lr=1e-2, epochs=2))
    assert stats["gradient_steps"] == 8 and math.isfinite(stats["loss_policy"])
    assert stats["clip_fraction"] >= 0 and stats["kl_prior"] > 0
    with torch.no_grad():
        mean = ac.distribution(batch).mean[:, 0]
    assert float(mean.mean()) > 0.05


def test_nonfinite_losses_are_skipped_counted_and_abort(monkeypatch):
    ac = tiny_actor_critic()
    batch = synthetic_batch(ac, n=64)
    ppo = PPOConfig(minibatch_size=16, frames_per_batch=64, total_frames=64)
    update = inputs(ac, batch, ppo, max_bad=5)
    before = [p.detach().clone() for p in ac.parameters()]
    real = RefinementPrior.kl
    monkeypatch.setattr(RefinementPrior, "kl", lambda self, policy, cached: real(self, policy, cached) * math.nan)
    stats = ppo_update(update)  # 4 minibatches, all NaN: counted, not stepped
    assert stats == {"gradient_steps": 0.0, **{k: v for k, v in stats.items() if k.startswith(("grad_norm_", "first_"))}}
    assert update.faults.skipped == {"loss": 4, "grad": 0} and update.faults.in_a_row == 4
    assert all(torch.equal(a, p) for a, p in zip(before, ac.parameters()))
    with pytest.raises(FloatingPointError, match=r"test: 5 non-finite losses/gradients in a row .*last good "
                                                 r"checkpoint: none yet"):
        ppo_update(update)


# ---------------------------------------------------------------- advantages and explained variance


def test_lambda_one_targets_are_discounted_returns_over_the_scale():
    ac = tiny_actor_critic()
    torch.nn.init.zeros_(ac.value_head.net[-1].weight)  # V ≡ 0: the targets are the returns themselves
    gamma = 0.9
    batch = TensorDict(cached_outputs((1, 4)), batch_size=[1, 4])
    batch["next"] = TensorDict(cached_outputs((1, 4), seed=1), batch_size=[1, 4])
    batch["next", "reward"] = torch.tensor([[[1.0], [2.0], [3.0], [4.0]]])
    done = torch.tensor([[[False], [True], [False], [False]]])  # the episode ends after step 1 (a crash)
    batch["next", "done"], batch["next", "terminated"] = done, done.clone()
    scale = ReturnScale(1, gamma)
    scale.var = 4.0  # std 2
    estimate_advantages(batch, ac, gamma, 1.0, scale)
    expected = torch.tensor([[1 + gamma * 2, 2, 3 + gamma * 4, 4]]) / 2.0
    torch.testing.assert_close(batch["value_target"], expected)
    torch.testing.assert_close(batch["advantage"], expected)  # A = target − V, V = 0
    assert batch["state_value"].abs().max() == 0


def test_gae_bootstraps_at_the_time_limit_and_not_at_a_crash():
    """A non-zero critic (V ≡ c): the last step of an episode cut by the 15 s limit bootstraps γ·V(next); one that
    crashed does not. Both are 'done'; only the crash is 'terminated'."""
    ac = tiny_actor_critic()
    c, gamma, lmbda = 0.7, 0.9, 0.95
    torch.nn.init.zeros_(ac.value_head.net[-1].weight)
    torch.nn.init.constant_(ac.value_head.net[-1].bias, c)
    targets = {}
    for ending, terminated in (("time limit", False), ("crash", True)):
        batch = TensorDict(cached_outputs((1, 3)), batch_size=[1, 3])
        batch["next"] = TensorDict(cached_outputs((1, 3), seed=1), batch_size=[1, 3])
        batch["next", "reward"] = torch.tensor([[[1.0], [1.0], [-5.0]]])
        batch["next", "done"] = torch.tensor([[[False], [False], [True]]])
        batch["next", "terminated"] = torch.tensor([[[False], [False], [terminated]]])
        estimate_advantages(batch, ac, gamma, lmbda, None)
        targets[ending] = batch["value_target"][0]
        last = -5.0 + (0.0 if terminated else gamma * c)
        torch.testing.assert_close(batch["advantage"][0, 2], torch.tensor(last - c))
        delta_1 = 1.0 + gamma * c - c
        torch.testing.assert_close(batch["advantage"][0, 1], torch.tensor(delta_1 + gamma * lmbda * (last - c)))
    assert float(targets["time limit"][2] - targets["crash"][2]) == pytest.approx(gamma * c)


def test_explained_variance():
    target = torch.tensor([1.0, 2.0, 3.0, 4.0])
    assert explained_variance(TensorDict({"value_target": target, "state_value": target}, [4])) == 1.0
    flat = TensorDict({"value_target": target, "state_value": torch.full((4,), 9.0)}, [4])
    assert explained_variance(flat) == pytest.approx(0.0)
    half = TensorDict({"value_target": target, "state_value": target / 2}, [4])
    assert explained_variance(half) == pytest.approx(1 - float((target / 2).var() / target.var()))
    assert math.isnan(explained_variance(TensorDict({"value_target": torch.ones(4), "state_value": target}, [4])))


# ---------------------------------------------------------------- return scale, prior, KL coefficient


def discounted_returns(rewards: np.ndarray, dones: np.ndarray, gamma: float, start: np.ndarray) -> tuple:
    """G_t = γ G_{t−1} + r_t per env, reset to 0 after an episode ends; (all G, carried G)."""
    seen, g = [], start.copy()
    for t in range(rewards.shape[1]):
        g = gamma * g + rewards[:, t]
        seen.append(g.copy())
        g = np.where(dones[:, t], 0.0, g)
    return np.stack(seen), g


def test_return_scale_std_is_numpys_over_the_discounted_returns():
    gamma = 0.9
    rng = np.random.default_rng(0)
    rewards = [rng.normal(1.0, 2.0, size=(2, 6)), rng.normal(-1.0, 3.0, size=(2, 5))]
    dones = [np.zeros((2, 6), bool), np.zeros((2, 5), bool)]
    dones[0][0, 2] = dones[0][1, 4] = dones[1][0, 0] = True  # episode resets in both envs, across batches
    scale, carried, every = ReturnScale(2, gamma), np.zeros(2), []
    for r, d in zip(rewards, dones, strict=True):
        scale.update(torch.tensor(r, dtype=torch.float32), torch.tensor(d))
        seen, carried = discounted_returns(r.astype(np.float32).astype(np.float64), d, gamma, carried)
        every.append(seen.ravel())
        assert scale.std == pytest.approx(float(np.std(np.concatenate(every))), rel=1e-6)
    assert scale.count == 22
    np.testing.assert_allclose(scale.returns.numpy(), carried)
    # by hand, env 0 of the first batch: 1 reward, then γ·prev + r, reset after step 2
    r0 = rewards[0][0].astype(np.float32).astype(np.float64)
    assert every[0].reshape(6, 2)[2, 0] == pytest.approx(gamma**2 * r0[0] + gamma * r0[1] + r0[2])
    assert every[0].reshape(6, 2)[3, 0] == pytest.approx(r0[3])

    restored = ReturnScale(2, gamma)
    restored.load_state_dict(scale.state_dict())
    assert restored.std == scale.std and torch.equal(restored.returns, scale.returns)
    more = torch.tensor(rng.normal(size=(2, 3)), dtype=torch.float32)
    scale.update(more, torch.zeros(2, 3, dtype=torch.bool))
    restored.update(more, torch.zeros(2, 3, dtype=torch.bool))
    assert restored.std == scale.std and restored.count == 28


def test_prior_kl_is_zero_then_grows_and_the_prior_stays_frozen():
    ac = tiny_actor_critic(dims=("acceleration", "lateral_offset"))
    prior = RefinementPrior(ac.refinement)
    cached = cached_outputs((8,))
    assert prior.kl(ac.distribution(cached), cached).abs().max() < 1e-6
    with torch.no_grad():
        for p in ac.refinement.parameters():
            p.add_(0.1 * torch.randn_like(p))
    kl = prior.kl(ac.distribution(cached), cached)
    assert kl.shape == (8,) and (kl > 0).all() and kl.requires_grad
    assert not any(p.requires_grad for p in prior.head.parameters())
    assert not torch.equal(prior.head.log_std, ac.refinement.log_std)  # a copy, not the live head
    again = RefinementPrior(ac.refinement)
    again.load_state_dict(prior.state_dict())
    assert again.kl(ac.distribution(cached), cached).tolist() == pytest.approx(kl.tolist())


def test_adaptive_kl_coefficient_doubles_and_halves():
    coeff = AdaptiveKLCoefficient(0.01, target=0.02)
    assert coeff.update(0.031) == pytest.approx(0.02)  # > 1.5 × target
    assert coeff.update(0.05) == pytest.approx(0.04)
    assert coeff.update(0.02) == pytest.approx(0.04)  # within the band: unchanged
    assert coeff.update(0.029) == pytest.approx(0.04)
    assert coeff.update(0.014) == pytest.approx(0.04)  # 0.014 > 0.02 / 1.5 = 0.0133
    assert coeff.update(0.013) == pytest.approx(0.02)  # < target / 1.5
    assert coeff.update(math.nan) == pytest.approx(0.02)  # a skipped batch changes nothing
    fixed = AdaptiveKLCoefficient(0.01, target=0.0)
    assert [fixed.update(kl) for kl in (10.0, 0.0, 1e-9)] == [0.01, 0.01, 0.01]


def test_actor_parameters_leave_log_std_and_the_frozen_backbone_out():
    ac = tiny_actor_critic()
    names = {id(p): n for n, p in ac.named_parameters()}
    actor = {names[id(p)] for p in ac.actor_parameters()}
    assert actor == {n for n in names.values() if n.startswith("refinement.net.")}
    assert not any(p.requires_grad for p in ac.model.parameters())
    ac.train()
    assert ac.refinement.training and not ac.model.training  # dropout stays off in the backbone
    assert set(CACHED_KEYS) == {"plan_traj", "plan_logits", *FEATURE_KEYS, "topk_tokens", "topk_valid", "topk_motion",
                                "agent_features", "agents_present", "agent_motion",
                                LANE_KEY, GAP_KEY, CUT_IN_KEY, REACH_KEY}


def test_the_anchor_pulls_the_head_back_to_the_prior_on_its_states():
    ac = tiny_actor_critic()
    prior = RefinementPrior(ac.refinement)
    with torch.no_grad():  # a head that has drifted: it brakes on every state
        ac.refinement.net[-1].bias[0] = -1.0
    anchor = TensorDict(cached_outputs((512,), seed=3), batch_size=[512])
    batch = synthetic_batch(ac, seed=1)
    batch["advantage"] = torch.zeros(256)  # no policy signal: only the anchor moves the head
    ppo = PPOConfig(epochs=20, minibatch_size=64, frames_per_batch=256, anchor_coeff=1.0)
    optimizer = torch.optim.Adam(ac.parameters(), lr=3e-3)
    faults = FaultCounter("test", 100, Path("/nonexistent/last"))
    with torch.no_grad():
        before = float(prior.kl(ac.distribution(anchor), anchor).mean())
    stats = ppo_update(UpdateInputs(batch, ac, prior, optimizer, ppo, 0.0, faults, epochs=20, anchor=anchor))
    with torch.no_grad():
        after = float(prior.kl(ac.distribution(anchor), anchor).mean())
    assert before > 0.3 and after < 0.1 * before
    assert stats["grad_norm_anchor"] > 0 and 0 < stats["anchor_kl"] < before
    plain = ppo_update(inputs(tiny_actor_critic(), synthetic_batch(tiny_actor_critic()), PPOConfig(
        minibatch_size=64, frames_per_batch=256)))
    assert "anchor_kl" not in plain and "grad_norm_anchor" not in plain


def test_anchor_mean_std_pulls_a_small_bias_harder_than_the_exploration_sigma():
    pulls = {}
    for mean_std in (0.0, 0.3):
        ac = tiny_actor_critic()
        prior = RefinementPrior(ac.refinement)
        with torch.no_grad():  # a small bias, as the pool heads kept in nominal traffic
            ac.refinement.net[-1].bias[0] = -0.05
        anchor = TensorDict(cached_outputs((512,), seed=3), batch_size=[512])
        batch = synthetic_batch(ac, seed=1)
        batch["advantage"] = torch.zeros(256)
        ppo = PPOConfig(epochs=1, minibatch_size=64, frames_per_batch=256, anchor_coeff=1.0,
                        anchor_mean_std=mean_std)
        torch.manual_seed(0)  # the same anchor states in both runs
        faults = FaultCounter("test", 100, Path("/nonexistent/last"))
        pulls[mean_std] = ppo_update(UpdateInputs(batch, ac, prior, torch.optim.Adam(ac.parameters(), lr=0.0),
                                                  ppo, 0.0, faults, epochs=1, anchor=anchor))["grad_norm_anchor"]
    variance = float((2 * ac.refinement.log_std[0].detach()).exp())  # the exploration σ², 1 at initialisation
    assert pulls[0.3] / pulls[0.0] == pytest.approx(variance / 0.09, rel=1e-3)  # the mean term at σ 0.3


def test_anchor_states_cache_the_backbone_on_a_dataset_split(monkeypatch):
    scenes = empty_scene((10,), with_data=True)
    scenes["ego_status"][:, 0] = torch.arange(10.0)  # ten different speeds: different backbone outputs
    seen = {}
    monkeypatch.setattr(anchor_module, "open_split", lambda root, split: seen.update(split=split) or scenes)
    ac = tiny_actor_critic()
    states = anchor_module.anchor_states(ac, "somewhere", "nominal-train", samples=6, seed=0)
    assert seen["split"] == "nominal-train" and states.batch_size == torch.Size([6])
    assert set(states.keys()) == set(CACHED_KEYS)
    order = torch.randperm(10, generator=torch.Generator().manual_seed(0))[:6]
    torch.testing.assert_close(states["plan_traj"], ac.backbone(scenes[order])["plan_traj"])
    assert anchor_module.anchor_states(ac, "x", "y", samples=100, seed=0).batch_size == torch.Size([10])
    scenes["critical"][:, 0] = torch.linspace(0.0, 0.9, 10)  # scene i: its first agent's label 0.1 · i
    scenes["agents_valid"][:, 0, -1] = True
    scenes["critical"][:5, 1] = 0.95  # scenes 0-4: a second agent, absent, would be the most critical
    calm = anchor_module.anchor_states(ac, "x", "y", samples=3, seed=0, max_criticality=0.45)
    expected = [int(i) for i in torch.randperm(10, generator=torch.Generator().manual_seed(0)) if i < 5][:3]
    torch.testing.assert_close(calm["plan_traj"], ac.backbone(scenes[torch.tensor(expected)])["plan_traj"])
    assert anchor_module.anchor_states(ac, "x", "y", samples=100, seed=0, max_criticality=0.45).batch_size == \
        torch.Size([5])  # fewer calm scenes than asked for: all of them
    scenes["critical"][:, 0] = 0.9
    with pytest.raises(ConfigError, match=r"anchor_max_criticality=0.45 leaves no scene of anchor_data='x'"):
        anchor_module.anchor_states(ac, "x", "y", samples=3, seed=0, max_criticality=0.45)
    monkeypatch.undo()
    with pytest.raises(ConfigError, match=r"anchor_data='/nonexistent/data', anchor_split='nominal-train'.*manifest"):
        anchor_module.anchor_states(ac, "/nonexistent/data", "nominal-train", 6, 0)
