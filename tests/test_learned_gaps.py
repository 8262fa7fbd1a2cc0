"""The learned gap reading (``ppo.head.learned_gaps``): a net beside the policy head predicts the side-lane gaps from
FocalAD's outputs (an MLP on the head's inputs, or with ``lane_query`` a LaneQuery over every agent), the update
regresses it on the batch's true gaps (in its own clipped group with ``ppo.gap_grad_norm``), and the head (and a
``lane_safety`` mask) read the prediction, never the scene's gaps.

Real numbers: a tiny FocalAD, one Collector batch from the fine-tuning env, the real update.
"""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch
from conftest import TINY
from test_trainable_parts import collect, one_step_ppo, save_and_check_it_acts_as_trained, update_inputs

from focalad_rl.algos.actor import CHOICE_KEY, LOG_PROB_KEY, make_actor_critic
from focalad_rl.algos.ppo_update import ppo_update
from focalad_rl.algos.prior import RefinementPrior
from focalad_rl.config import ConfigError
from focalad_rl.lane_relation import GAP_NAMES, MAX_GAP
from focalad_rl.model import FocalAD
from focalad_rl.model.head_spec import HeadSpec
from focalad_rl.model.refinement import AGENT_KEYS, GAP_KEY, lane_probabilities, policy_kl

READINGS = [False, True]  # lane_query: the MLP on the head's inputs, the LaneQuery over every agent


def gap_actor(train, seed: int = 0, **flags):
    torch.manual_seed(seed)
    spec = HeadSpec(lane_change=True, lane_change_logit=-1.0, action="executed", train=list(train), hidden_dim=32,
                    agent_tokens=True, agent_motion=True, learned_gaps=True, **flags)
    return make_actor_critic(FocalAD(replace(TINY)), spec, value_hidden_dim=32)


@pytest.fixture(scope="module")
def collected():
    return collect(gap_actor(("all",)))


def first_layer(head):
    """The gap net's first learned layer: the MLP's, or the LaneQuery's per-agent map."""
    return head.gap_net.query.agent.fc1 if head.lane_query else head.gap_net[0]


def last_layer(head):
    """The gap net's output layer: [12] (the MLP) or [2] per lane slot (the LaneQuery's)."""
    return head.gap_net.out if head.lane_query else head.gap_net[-1]


def lane_probs(head, outputs):
    """[B, 3] probability of keep, left, right (summed over plan modes)."""
    return lane_probabilities(head.distribution(outputs))


def policy_inputs(ac, batch):
    return ac.features(batch) if ac.backbone_learns else batch


@pytest.mark.parametrize("lane_query", READINGS)
@pytest.mark.parametrize("train", [("head",), ("all",)])
def test_a_fresh_learned_gap_head_is_the_pretrained_policy_and_its_regression_learns_the_true_gaps(collected, train,
                                                                                                   lane_query):
    batch, _ = collected
    ac = gap_actor(train, lane_query=lane_query)
    with torch.no_grad():  # the policy layers' zero output: what the prediction says changes nothing yet
        dist = ac.distribution(policy_inputs(ac, batch))
        assert float((dist.log_prob(batch[CHOICE_KEY]) - batch[LOG_PROB_KEY]).abs().max()) < 1e-5
    inputs, _ = update_inputs(ac, batch, one_step_ppo(), lr=1e-2)
    stats = ppo_update(inputs)
    assert stats["first_ratio_max_dev"] < 1e-5 and stats["grad_norm_gaps"] > 0
    errors = [stats["gap_abs_error"]] + [ppo_update(inputs)["gap_abs_error"] for _ in range(15)]
    assert errors[-1] < 0.7 * errors[0], errors  # it fits the batch's gaps, the scene's own detections


@pytest.mark.parametrize("lane_query", READINGS)
@pytest.mark.parametrize("train", [("head",), ("all",)])
def test_the_gap_regression_reaches_the_gap_net_and_the_learning_backbone_never_the_policy_layers(collected, train,
                                                                                                  lane_query):
    batch, _ = collected
    ac = gap_actor(train, lane_query=lane_query)
    head = ac.refinement
    error = head.predicted_gaps(policy_inputs(ac, batch)) - batch[GAP_KEY]
    error.square().mean().backward()
    assert all(p.grad is None for p in head.net.parameters())
    assert all(p.grad is not None for p in head.gap_net.parameters())
    assert all(float(p.grad.abs().max()) > 0 for p in first_layer(head).parameters())
    for part, module in (("encoder", ac.model.encoder), ("elai", ac.model.elai), ("planner", ac.model.planner)):
        grads = [p.grad for p in module.parameters() if p.grad is not None]
        if ac.backbone_learns:  # ELAI learns to carry the gaps (its features and picks are what the net reads)
            assert grads and any(float(g.abs().max()) > 0 for g in grads), part
        else:
            assert not grads, part
    ac.zero_grad(set_to_none=True)
    dist = ac.distribution(policy_inputs(ac, batch))  # PPO's own terms never reach the gap net: it reads detached
    dist.log_prob(batch[CHOICE_KEY]).sum().backward()
    assert all(p.grad is None for p in head.gap_net.parameters())


def test_with_gap_coeff_zero_the_gap_net_never_moves(collected):
    batch, _ = collected
    ac = gap_actor(("all",))
    before = [p.detach().clone() for p in ac.refinement.gap_net.parameters()]
    inputs, _ = update_inputs(ac, batch, one_step_ppo(gap_coeff=0.0), lr=1e-2)
    stats = ppo_update(inputs)
    assert "grad_norm_gaps" not in stats and "gap_abs_error" not in stats
    assert all(torch.equal(b, p) for b, p in zip(before, ac.refinement.gap_net.parameters(), strict=True))


@pytest.mark.parametrize("lane_query", READINGS)
def test_the_head_reads_the_prediction_and_a_safety_mask_reads_it_instead_of_the_scene(collected, lane_query):
    batch, _ = collected
    ac = gap_actor(("head",), lane_safety=True, lane_query=lane_query)
    head = ac.refinement
    assert GAP_KEY not in head.scene_keys()
    scene_gaps_gone = batch.exclude(GAP_KEY)  # the scene's true gaps are not needed to act
    last = last_layer(head)
    with torch.no_grad():
        last.weight.zero_()
        last.bias.copy_(torch.tensor([MAX_GAP, 0.0] * (last.bias.numel() // 2)))  # every lane empty: changes allowed
        probs = lane_probs(head, scene_gaps_gone)
        available = batch["lane_available"].bool()
        assert bool((probs[:, 1:][available[:, 1:]] > 0).all())
        last.bias.zero_()  # every car touching the ego: no change is safe
        probs = lane_probs(head, scene_gaps_gone)
        assert float(probs[:, 1:].max()) == 0.0
        torch.nn.init.normal_(head.net[-1].weight)  # once the policy layers read their inputs, so does the action
        before = head.distribution(scene_gaps_gone).logits.clone()
        last.bias.fill_(1.0)
        assert float((head.distribution(scene_gaps_gone).logits - before).abs().max()) > 1e-6


def test_a_mask_on_learned_gaps_offers_the_prior_the_policy_s_lanes(collected):
    batch, _ = collected
    ac = gap_actor(("head",), lane_safety=True)
    head = ac.refinement
    prior = RefinementPrior(head)
    empty = torch.tensor([MAX_GAP, 0.0] * (len(GAP_NAMES) // 2))
    with torch.no_grad():  # the prior's gap net reads every lane as touching (shut), the trained one as empty (open)
        last_layer(prior.head).weight.zero_()
        last_layer(prior.head).bias.zero_()
        last_layer(head).weight.zero_()
        last_layer(head).bias.copy_(empty)
        policy = head.distribution(batch)
        changes = lane_probs(head, batch)[:, 1:].sum(-1)
        assert float(changes.max()) > 0.01  # the policy offers lane changes
        own_mask = policy_kl(policy, prior.distribution(batch))
        assert float(own_mask.max()) > 100  # the prior's own mask would cost ~1e4 nats per unit of change mass
        # same policy layers, the prior on the policy's lanes: nothing to pay
        assert float(prior.kl(policy, batch).abs().max()) < 1e-5


@pytest.mark.parametrize("lane_query", READINGS)
def test_a_learned_gap_network_saved_and_reloaded_acts_identically(collected, tmp_path, lane_query):
    batch, _ = collected
    ac = gap_actor(("all",), lane_query=lane_query)
    inputs, _ = update_inputs(ac, batch, one_step_ppo(), lr=1e-2)
    for _ in range(3):
        ppo_update(inputs)
    save_and_check_it_acts_as_trained(ac, tmp_path / "gaps", seed=500_003, steps=3)


def test_learned_gaps_is_scene_only_and_cannot_be_read_beside_the_hand_gaps():
    assert HeadSpec(learned_gaps=True).scene_only()
    with pytest.raises(ConfigError, match="learned_gaps=true predicts the gaps that gap_features=true reads"):
        HeadSpec(learned_gaps=True, gap_features=True)
    with pytest.raises(ValueError, match="needs a head built with learned_gaps=True"):
        make_actor_critic(FocalAD(replace(TINY)), HeadSpec()).refinement.predicted_gaps({})
    assert HeadSpec(learned_gaps=True, lane_query=True).scene_only()
    with pytest.raises(ConfigError, match="lane_query=true is a way to read the learned gaps"):
        HeadSpec(lane_query=True)


def test_a_lane_query_reads_every_present_agent_and_nothing_of_an_absent_one(collected):
    batch, _ = collected
    head = gap_actor(("head",), lane_query=True).refinement
    flat = batch.reshape(-1)
    outputs = {k: flat[k] for k in AGENT_KEYS}
    present = outputs["agents_present"]
    count = present.sum(-1)
    row = int(((count > 0) & (count < present.shape[-1])).nonzero()[0, 0])  # some agents present, some absent
    one = {k: v[row:row + 1].clone() for k, v in outputs.items()}
    with torch.no_grad():
        base = head.predicted_gaps(one)
        absent = (~one["agents_present"][0]).nonzero().flatten()
        assert 0 < absent.numel() < present.shape[-1]
        far = one["agent_features"].clone()
        far[0, absent] = 100.0  # what sits in an absent agent's row is never read
        assert torch.equal(head.predicted_gaps({**one, "agent_features": far}), base)
        slot = int(one["agents_present"][0].nonzero()[0, 0])
        moved = one["agent_motion"].clone()
        moved[0, slot, 0] += 5.0  # a present agent 5 m further along at 0.5 s changes the reading
        assert float((head.predicted_gaps({**one, "agent_motion": moved}) - base).abs().max()) > 1e-6
        nobody = {**one, "agents_present": torch.zeros_like(one["agents_present"])}
        assert torch.isfinite(head.predicted_gaps(nobody)).all()  # the empty token is always there to attend to


@pytest.mark.parametrize("lane_query", READINGS)
def test_with_gap_grad_norm_the_regression_is_clipped_in_its_own_group(collected, lane_query):
    batch, _ = collected
    bound = 1e-3
    ac = gap_actor(("all",), lane_query=lane_query)
    inputs, _ = update_inputs(ac, batch, one_step_ppo(gap_grad_norm=bound, max_grad_norm_actor=10.0), lr=0.0)
    stats = ppo_update(inputs)  # lr 0: the step leaves every gradient where the update put it
    gap_grad = torch.sqrt(sum(p.grad.square().sum() for p in ac.refinement.gap_net.parameters()))
    assert stats["grad_norm_gap_group"] > bound  # the raw regression gradient is larger than its bound ...
    assert 0 < float(gap_grad) <= bound * 1.0001  # ... and only its own clip scaled what the gap net received
    shared = gap_actor(("all",), lane_query=lane_query)
    inputs, _ = update_inputs(shared, batch, one_step_ppo(max_grad_norm_actor=10.0), lr=0.0)
    stats = ppo_update(inputs)
    shared_grad = torch.sqrt(sum(p.grad.square().sum() for p in shared.refinement.gap_net.parameters()))
    assert "grad_norm_gap_group" not in stats and float(shared_grad) > bound  # in the head's group: not clipped
