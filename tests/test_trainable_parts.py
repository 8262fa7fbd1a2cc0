"""FocalAD itself learning under PPO (``ppo.head.train``): the ratio of an unchanged policy is 1 whichever parts
learn, gradients reach exactly the named parts, the prior's network stays frozen, the imitation and hindsight
score terms act only with a weight, and the executed-segment policy scores what the env executes.

Real numbers: a tiny FocalAD, one Collector batch from the fine-tuning env, the real update.
"""

from __future__ import annotations

import copy
from dataclasses import replace
from pathlib import Path

import pytest
import torch
from conftest import TINY
from test_model import make_scene  # tests/ is on sys.path under pytest's default import mode
from torchrl.collectors import Collector

import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids)
from focalad_rl.algos import imitation_term as imitation_module
from focalad_rl.algos.actor import ACTION_KEY, CHOICE_KEY, LOG_PROB_KEY, collection_policy, make_actor_critic
from focalad_rl.algos.finetune_env import FinetuneEnvFactory
from focalad_rl.algos.hindsight import KNOWN_KEY, TARGET_KEY, write_hindsight_targets
from focalad_rl.algos.imitation_term import ImitationTerm
from focalad_rl.algos.ppo_config import PPOConfig
from focalad_rl.algos.ppo_update import UpdateInputs, ppo_update
from focalad_rl.algos.prior import PRIOR_KEY, RefinementPrior
from focalad_rl.algos.training_run import FaultCounter
from focalad_rl.config import ConfigError
from focalad_rl.losses.config import LossConfig
from focalad_rl.model import FocalAD
from focalad_rl.model.head_spec import TRAINABLE_PARTS, HeadSpec

FRAMES = 16
#: the trainable choices a user writes, and the parts each must reach
CHOICES = {("head",): {"head"}, ("head", "planner"): {"head", "planner"},
           ("head", "planner", "elai"): {"head", "planner", "elai"}, ("all",): set(TRAINABLE_PARTS),
           ("elai",): {"elai"}}


def actor(train, seed: int = 0, lane_change: bool = True, action: str = "executed", use_elai: bool = True,
          agent_tokens: bool = False, agent_motion: bool = False):
    """The same weights whatever ``train`` says (one seed), a lane-changing head that samples changes."""
    torch.manual_seed(seed)
    model = FocalAD(replace(TINY, use_elai=use_elai))
    spec = HeadSpec(lane_change=lane_change, lane_change_logit=-1.0, action=action, train=list(train),
                    hidden_dim=32, agent_tokens=agent_tokens, agent_motion=agent_motion)
    return make_actor_critic(model, spec, value_hidden_dim=32)


def collect(ac, frames: int = FRAMES, seed: int = 0):
    env = FinetuneEnvFactory("focalad/adversarial-v0", {"duration": 3.0})()
    gym_env, executed = env.base_env._env, []
    step = gym_env.step
    gym_env.step = lambda action: (executed.append(torch.as_tensor(action).clone()), step(action))[1]
    env.set_seed(seed)
    collector = Collector(env, collection_policy(ac, hold_mode_decisions=2), frames_per_batch=frames,
                          total_frames=frames, auto_register_policy_transforms=False)
    batch = next(iter(collector)).clone()
    collector.shutdown()
    return batch, torch.stack(executed)


@pytest.fixture(scope="module")
def collected():
    return collect(actor(("all",)))


def update_inputs(ac, batch, ppo: PPOConfig, imitation=None, lr: float = 1e-3) -> tuple[UpdateInputs, RefinementPrior]:
    batch = batch.clone()
    g = torch.Generator().manual_seed(1)
    batch["advantage"] = torch.randn(batch.shape, generator=g)
    batch["value_target"] = torch.randn(batch.shape, generator=g)
    prior = RefinementPrior(ac.refinement, ac.model if ac.backbone_learns else None)
    if ac.backbone_learns:
        prior.cache(batch)
    optimizer = torch.optim.Adam([p for p in ac.parameters() if p.requires_grad], lr=lr)
    faults = FaultCounter("test", 100, Path("/nonexistent/last"))
    return UpdateInputs(batch.reshape(-1), ac, prior, optimizer, ppo, 0.01, faults, epochs=1,
                        imitation=imitation), prior


def one_step_ppo(**changes) -> PPOConfig:
    return PPOConfig(minibatch_size=FRAMES, frames_per_batch=FRAMES, total_frames=FRAMES, **changes)


def parts_of(ac) -> dict[str, list[torch.nn.Parameter]]:
    return {"head": list(ac.refinement.parameters()), "encoder": list(ac.model.encoder.parameters()),
            "elai": list(ac.model.elai.parameters()), "planner": list(ac.model.planner.parameters())}


@pytest.mark.parametrize("train", list(CHOICES))
def test_unchanged_policy_ratio_is_one_and_gradients_reach_exactly_the_named_parts(collected, train):
    batch, _ = collected
    ac = actor(train)
    assert not ac.model.training and ac.backbone_learns == bool(CHOICES[train] - {"head"})
    # the policy PPO scores, run inside the minibatch (eval mode: dropout 0.1 is configured and off)
    with torch.no_grad():
        dist = ac.distribution(ac.features(batch))
        assert float((dist.log_prob(batch[CHOICE_KEY]) - batch[LOG_PROB_KEY]).abs().max()) < 1e-5
    inputs, prior = update_inputs(ac, batch, one_step_ppo())
    prior_weights = {k: v.clone() for k, v in prior.backbone.state_dict().items()} if prior.backbone else {}
    before = {name: [p.detach().clone() for p in params] for name, params in parts_of(ac).items()}
    stats = ppo_update(inputs)
    assert stats["gradient_steps"] == 1.0 and stats["first_ratio_max_dev"] < 1e-5  # the update's own ratio
    for part, params in parts_of(ac).items():
        grads = [p.grad for p in params if p.grad is not None]
        moved = any(not torch.equal(b, p) for b, p in zip(before[part], params, strict=True))
        if part in CHOICES[train]:
            assert grads and any(float(g.abs().max()) > 0 for g in grads), part
            assert moved, part
        else:
            assert not grads and not moved, part
    for key, value in prior_weights.items():  # the prior reads the pretrained network, which no step touches
        assert torch.equal(prior.backbone.state_dict()[key], value), key
    if ac.backbone_learns:
        for name in ("grad_norm_backbone", *(f"grad_norm_{p}" for p in CHOICES[train] - {"head"})):
            assert stats[name] > 0, name


def test_the_stored_action_is_what_the_env_executed_and_what_the_segment_scores(collected):
    batch, executed = collected
    assert batch[CHOICE_KEY].shape == (FRAMES, 5)  # (mode, lane) index + waypoints 0 and 1
    torch.testing.assert_close(batch[ACTION_KEY], executed.to(torch.float32), atol=0, rtol=0)
    torch.testing.assert_close(batch[ACTION_KEY][:, :4], batch[CHOICE_KEY][:, 1:], atol=0, rtol=0)
    lanes = batch[CHOICE_KEY][:, 0].long() % 3
    assert (lanes != 0).any() and (lanes == 0).any()  # lane changes were sampled, through the map's mask


def test_a_fresh_executed_head_drives_the_pretrained_plan_as_the_refinement_head_does(collected):
    batch, _ = collected
    for lane_change in (False, True):
        segment, refinement = (actor(("head",), lane_change=lane_change, action=a) for a in ("executed", "refinement"))
        out = segment.features(batch)
        d_seg, d_ref = segment.distribution(out), refinement.distribution(out)
        torch.testing.assert_close(segment.refinement.action(d_seg, out["plan_traj"], d_seg.deterministic),
                                   refinement.refinement.action(d_ref, out["plan_traj"], d_ref.deterministic))


def test_the_prior_kl_sees_the_planner_drift(collected):
    """With the executed-segment policy the KL to the pretrained policy grows when the planner moves the plan,
    even with the head untouched: the prior keeps the network's executed behaviour, not only the head's."""
    batch, _ = collected
    ac = actor(("head", "planner"))
    prior = RefinementPrior(ac.refinement, ac.model)
    prior.cache(batch)
    with torch.no_grad():
        assert float(prior.kl(ac.distribution(ac.features(batch)), batch[PRIOR_KEY]).abs().max()) < 1e-5
        for p in ac.model.planner.parameters():
            p.add_(0.05 * torch.randn_like(p))
        assert float(prior.kl(ac.distribution(ac.features(batch)), batch[PRIOR_KEY]).mean()) > 1e-3


def test_the_imitation_term_acts_only_with_a_weight_and_only_on_the_backbone(collected, monkeypatch):
    batch, _ = collected
    scenes = make_scene(12)
    monkeypatch.setattr(imitation_module, "open_split", lambda root, split: scenes)
    loss = LossConfig(score=1.0, score_target="critical_or_leader")
    moved = {}
    for coeff in (0.0, 1.0):
        ac = actor(("all",))
        term = ImitationTerm("somewhere", "nominal-train", samples=12, batch_size=8, loss=loss, seed=0)
        inputs, _ = update_inputs(ac, batch, one_step_ppo(bc_coeff=coeff), imitation=term)
        stats = ppo_update(inputs)
        assert ("grad_norm_bc" in stats) == (coeff > 0)
        if coeff > 0:
            assert stats["grad_norm_bc"] > 0 and stats["bc_total"] > 0
        moved[coeff] = [p.detach().clone() for p in ac.model.parameters()]
    plain = actor(("all",))
    inputs, _ = update_inputs(plain, batch, one_step_ppo())  # no imitation term at all
    ppo_update(inputs)
    assert all(torch.equal(a, b) for a, b in zip(moved[0.0], plain.model.parameters(), strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(moved[1.0], plain.model.parameters(), strict=True))


def test_the_hindsight_score_term_reaches_elai_only_with_a_weight_and_keeps_the_ratio(collected):
    batch, _ = collected
    batch = batch.clone()
    # the env's ids, read every step: within an episode a step's root ids are the previous step's next ids
    same_episode = ~batch["next", "done"].squeeze(-1)[:-1]
    assert torch.equal(batch["agent_ids"][1:][same_episode], batch["next", "agent_ids"][:-1][same_episode])
    write_hindsight_targets(batch, "critical_or_leader")
    assert batch[KNOWN_KEY].any() and float(batch[TARGET_KEY].max()) > 0
    elai = {}
    for train, coeff in ((("all",), 0.0), (("all",), 1.0), (("head",), 1.0), (("head", "planner"), 1.0)):
        ac = actor(train)
        inputs, _ = update_inputs(ac, batch, one_step_ppo(hindsight_score_coeff=coeff))
        stats = ppo_update(inputs)
        assert stats["first_ratio_max_dev"] < 1e-5
        on = coeff > 0 and ac.scores_learn  # neither ELAI nor the encoder learning: no score weights to teach
        assert ac.scores_learn == ("all" in train)
        assert ("grad_norm_hindsight_score" in stats) == on and ("hindsight_bce" in stats) == on
        if on:
            assert stats["grad_norm_hindsight_score"] > 0 and stats["hindsight_bce"] > 0
        elai[train, coeff] = [p.detach().clone() for p in ac.model.elai.parameters()]
    assert not all(torch.equal(a, b) for a, b in zip(elai[("all",), 0.0], elai[("all",), 1.0], strict=True))
    fresh = [p.detach() for p in actor(("head",)).model.elai.parameters()]
    assert all(torch.equal(a, b) for a, b in zip(elai[("head",), 1.0], fresh, strict=True))


def test_naming_a_part_the_model_lacks_or_a_refinement_action_for_a_learning_backbone_is_refused():
    with pytest.raises(ValueError, match="'elai', which this FocalAD does not have"):
        actor(("head", "elai"), use_elai=False)
    assert actor(("all",), use_elai=False).learning_parts.keys() == {"encoder", "planner"}
    with pytest.raises(ConfigError, match="set action=executed"):
        HeadSpec(train=["planner"])


def test_a_trained_network_saved_and_reloaded_acts_identically(collected, tmp_path):
    from focalad_rl.checkpoint import load_checkpoint

    batch, _ = collected
    ac = actor(("all",))
    inputs, _ = update_inputs(ac, batch, one_step_ppo(), lr=1e-2)
    for _ in range(3):
        ppo_update(inputs)
    pretrained = actor(("all",)).model
    assert not all(torch.equal(a, b) for a, b in zip(ac.model.parameters(), pretrained.parameters(), strict=True))
    path = save_and_check_it_acts_as_trained(ac, tmp_path / "tuned", seed=500_001, steps=4)
    model, _, _ = load_checkpoint(path)
    assert all(torch.equal(a, b) for a, b in zip(model.state_dict().values(), ac.model.state_dict().values()))


def save_and_check_it_acts_as_trained(ac, path, seed: int, steps: int):
    """Save ``ac`` as finetune does, reload it through FocalADPolicy and assert it acts exactly as the live modules
    for ``steps`` decisions of an adversarial episode; returns the checkpoint path."""
    from focalad_rl.checkpoint import save_checkpoint
    from focalad_rl.evaluation.policies import FocalADPolicy

    save_checkpoint(path, ac.model, meta={"command": "finetune", "head": ac.refinement.spec.to_dict()},
                    extra_modules={"refinement": ac.refinement, "value_head": ac.value_head})
    policy = FocalADPolicy(path)
    live = FocalADPolicy.from_modules(copy.deepcopy(ac.model), copy.deepcopy(ac.refinement), "live")
    env = FinetuneEnvFactory("focalad/adversarial-v0", {"duration": 3.0})().base_env._env
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        action = policy.act(obs)
        torch.testing.assert_close(torch.as_tensor(action), torch.as_tensor(live.act(obs)), atol=0, rtol=0)
        obs, *_ = env.step(action)
    return path


#: what a head reads of ELAI's top-k agents one by one: its HeadSpec flags, the output it reads last, and how many
#: inputs per pick that adds (D: the feature width)
PICK_READINGS = {"tokens": ({"agent_tokens": True}, "topk_tokens", lambda d: d + 1),
                 "motion": ({"agent_motion": True}, "topk_motion", lambda d: 2 * 6 + 1),
                 "tokens+motion": ({"agent_tokens": True, "agent_motion": True}, "topk_motion",
                                   lambda d: d + 1 + 2 * 6)}


@pytest.mark.parametrize("reads", sorted(PICK_READINGS))
@pytest.mark.parametrize("train", [("head",), ("all",)])
def test_a_head_reading_elais_top_k_one_by_one_keeps_the_ratio_learns_from_them_and_reloads(collected, train, reads,
                                                                                            tmp_path):
    batch, _ = collected
    flags, last_key, per_pick = PICK_READINGS[reads]
    ac = actor(train, **flags)
    k, d = ac.model.config.top_k, ac.model.feature_dim
    first = ac.refinement.net[0]
    assert first.in_features == actor(train).refinement.net[0].in_features + k * per_pick(d)
    with torch.no_grad():  # a fresh head is the pretrained plan whatever it reads: the collected log-probs hold
        dist = ac.distribution(ac.features(batch) if ac.backbone_learns else batch)
        assert float((dist.log_prob(batch[CHOICE_KEY]) - batch[LOG_PROB_KEY]).abs().max()) < 1e-5
    inputs, _ = update_inputs(ac, batch, one_step_ppo(), lr=1e-2)
    stats = ppo_update(inputs)
    assert stats["first_ratio_max_dev"] < 1e-5
    for _ in range(2):  # the zero-initialised last layer passes no gradient inward on the first step
        ppo_update(inputs)
    pick_columns = first.weight.grad[:, -k * per_pick(d):]  # the per-pick inputs join last
    assert float(pick_columns.abs().max()) > 0
    with torch.no_grad():  # what it learned reads the last of them: zeroing it moves the policy
        cached = ac.features(batch)
        blind = dict(cached, **{last_key: torch.zeros_like(cached[last_key])})
        assert float((ac.distribution(cached).logits - ac.distribution(blind).logits).abs().max()) > 1e-6
    save_and_check_it_acts_as_trained(ac, tmp_path / "picks", seed=500_002, steps=3)
