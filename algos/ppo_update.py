"""One PPO update, top to bottom (CleanRL's ``ppo_continuous_action.py`` layout), with its inputs in one object.

    advantages = estimate_advantages(batch, ...)        # GAE (or λ = 1 Monte-Carlo targets while warming up)
    stats = ppo_update(UpdateInputs(batch.reshape(-1), actor_critic, prior, optimizer, ppo, kl_coeff, ...))

Per minibatch: the clipped surrogate on log π(choice) — the executed mode and refinement only —, minus the
entropy bonus, plus ``kl_coeff`` · KL to the pretrained policy, plus the anchor, the imitation term and the
hindsight score term (``algos/hindsight.py``) when on, plus ``gap_coeff`` · the learned gap reading's regression
on the minibatch's true gaps (a head with ``learned_gaps``), plus ``unsafe_lane_coeff`` · −log(1 − the policy's
probability of changing into a lane the lane-safety rule calls unsafe on those true gaps), plus the L2 value
loss; one backward, then the head's, the learning backbone's and the critic's gradients clipped *separately* (one
shared norm lets the critic's or the backbone's swamp the head's). With ``ppo.gap_grad_norm`` > 0 the gap
regression is a fourth group: its gradient is taken on its own, clipped to that norm and added after the others
are clipped. With the backbone frozen every term reads the outputs cached in the batch; with backbone parts
learning the policy terms run FocalAD on the minibatch's scenes (eval mode, so an unchanged policy's ratio is 1:
``first_ratio_max_dev`` measures it on the update's first minibatch), and the prior reads the frozen network's
outputs cached per batch.
The critic always reads the collection-time features the advantages were estimated with.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.objectives.value.functional import generalized_advantage_estimate

from focalad_rl.algos.actor import CACHED_KEYS, CHOICE_KEY, LOG_PROB_KEY, VALUE_KEY, FocalADActorCritic
from focalad_rl.algos.hindsight import KNOWN_KEY, TARGET_KEY
from focalad_rl.algos.imitation_term import ImitationTerm
from focalad_rl.algos.ppo_config import PPOConfig
from focalad_rl.algos.prior import RefinementPrior, prior_inputs
from focalad_rl.algos.return_scale import ReturnScale
from focalad_rl.algos.training_run import FaultCounter, finite_gradients
from focalad_rl.losses.score import score_bce
from focalad_rl.model.refinement import GAP_KEY, LANE_KEY, lane_probabilities, unsafe_lanes

BACKBONE_CHUNK = 1024  # scenes per no-grad backbone pass over the next observations


@torch.no_grad()
def cache_next_features(batch: TensorDictBase, actor_critic: FocalADActorCritic) -> None:
    """Write the backbone outputs of every next observation into ``batch["next"]`` (once per batch)."""
    flat = batch.reshape(-1)
    parts = [actor_critic.backbone(flat["next"][i:i + BACKBONE_CHUNK]) for i in range(0, flat.numel(),
                                                                                     BACKBONE_CHUNK)]
    for key in CACHED_KEYS:
        batch["next", key] = torch.cat([p[key] for p in parts]).reshape(*batch.shape, *parts[0][key].shape[1:])


@torch.no_grad()
def estimate_advantages(batch: TensorDictBase, actor_critic: FocalADActorCritic, gamma: float, lmbda: float,
                        scale: ReturnScale | None) -> None:
    """GAE over ``batch`` [num_envs, T] (time last): writes advantage, value_target, state_value [num_envs, T].

    Rewards are divided by ``scale.std`` (return normalisation) when given; the scale itself is updated by the
    caller once per collected batch. Needs :func:`cache_next_features` first.
    """
    reward = batch["next", "reward"].squeeze(-1)
    if scale is not None:
        reward = reward / scale.std
    value = actor_critic.value(batch)
    next_value = actor_critic.value(batch["next"])
    done = batch["next", "done"].squeeze(-1)
    terminated = batch["next", "terminated"].squeeze(-1)
    advantage, target = generalized_advantage_estimate(
        gamma, lmbda, value.unsqueeze(-1), next_value.unsqueeze(-1), reward.unsqueeze(-1), done.unsqueeze(-1),
        terminated.unsqueeze(-1))
    batch["advantage"], batch["value_target"] = advantage.squeeze(-1), target.squeeze(-1)
    batch[VALUE_KEY] = value


def explained_variance(batch: TensorDictBase) -> float:
    """1 − Var(target − V) / Var(target) of the values the batch was estimated with (before the update)."""
    target, value = batch["value_target"].flatten(), batch[VALUE_KEY].flatten()
    var = target.var()
    return float(1 - (target - value).var() / var) if var > 0 else float("nan")


@dataclass
class UpdateInputs:
    """Everything one update reads.

    Attributes:
        batch: flat [N] batch with CACHED_KEYS, choice, choice_log_prob, advantage, value_target.
        train_actor: False while the critic warms up (only the value loss is stepped).
        epochs: passes over the batch.
        anchor: [S] nominal dataset states (``algos/anchor.py``), or None; each minibatch adds
            ``ppo.anchor_coeff`` · KL to the prior on as many of them, drawn at random.
        imitation: the imitation term (``algos/imitation_term.py``), or None; with ``ppo.bc_coeff`` > 0 and
            backbone parts learning, each actor step adds ``bc_coeff`` · its loss on a fresh dataset minibatch.
    """

    batch: TensorDictBase
    actor_critic: FocalADActorCritic
    prior: RefinementPrior
    optimizer: torch.optim.Optimizer
    ppo: PPOConfig
    kl_coeff: float
    faults: FaultCounter
    train_actor: bool = True
    epochs: int = 1
    anchor: TensorDictBase | None = None
    imitation: ImitationTerm | None = None


def ppo_update(inputs: UpdateInputs) -> dict[str, float]:
    """``inputs.epochs`` passes of shuffled minibatches; the mean of each logged term over the steps taken."""
    ppo, ac, batch = inputs.ppo, inputs.actor_critic, inputs.batch
    head_params = [p for p in ac.refinement.parameters() if p.requires_grad]
    backbone_params = [p for params in ac.backbone_parameters().values() for p in params]
    actor_params = head_params + backbone_params
    critic_params = list(ac.value_head.parameters())
    imitation = inputs.imitation if ppo.bc_coeff > 0 and ac.backbone_learns else None
    hindsight = ppo.hindsight_score_coeff > 0 and ac.scores_learn
    sums: dict[str, float] = {}
    first_step: dict[str, float] = {}  # measured once per update, reported as is
    steps = 0
    size = min(ppo.minibatch_size, batch.numel())
    for _ in range(inputs.epochs):
        order = torch.randperm(batch.numel())
        for start in range(0, batch.numel() - size + 1, size):
            minibatch = batch[order[start:start + size]]

            # critic: L2 on the normalised return target, at the features the advantages were estimated with
            loss_critic = 0.5 * (ac.value(minibatch) - minibatch["value_target"]).square().mean()
            loss = loss_critic
            terms = {"loss_critic": loss_critic.detach()}
            gap_term = None

            if inputs.train_actor:
                # actor: clipped surrogate over the executed choice, entropy, KL to the pretrained policy
                policy_inputs = _policy_inputs(ac, minibatch, ("scores",) if hindsight else ())
                dist = ac.distribution(policy_inputs)
                log_ratio = dist.log_prob(minibatch[CHOICE_KEY]) - minibatch[LOG_PROB_KEY]
                ratio = log_ratio.exp()
                advantage = minibatch["advantage"]
                advantage = (advantage - advantage.mean()) / (advantage.std() + 1e-8)
                surrogate = torch.max(-advantage * ratio,
                                      -advantage * ratio.clamp(1 - ppo.clip_epsilon, 1 + ppo.clip_epsilon))
                loss_policy = surrogate.mean()
                entropy = dist.entropy().mean()
                kl_prior = inputs.prior.kl(dist, prior_inputs(minibatch)).mean()
                loss = loss + loss_policy - ppo.entropy_coeff * entropy + inputs.kl_coeff * kl_prior
                actor_terms = {"policy": loss_policy, "kl": inputs.kl_coeff * kl_prior,
                               "entropy": ppo.entropy_coeff * entropy}
                if inputs.anchor is not None:  # nominal states: stay the pretrained plan (algos/anchor.py)
                    states = inputs.anchor[torch.randint(inputs.anchor.numel(), (size,))]
                    anchor_kl = inputs.prior.kl(ac.distribution(_policy_inputs(ac, states)), prior_inputs(states),
                                                ppo.anchor_mean_std or None).mean()
                    actor_terms["anchor"] = ppo.anchor_coeff * anchor_kl
                    loss = loss + actor_terms["anchor"]
                    terms["anchor_kl"] = anchor_kl.detach()
                if imitation is not None:  # expert states: pretraining's loss keeps the backbone's other outputs
                    bc = imitation(ac.model)
                    actor_terms["bc"] = ppo.bc_coeff * bc["total"]
                    loss = loss + actor_terms["bc"]
                    terms.update({f"bc_{k}": bc[k].detach() for k in ("total", "plan", "motion", "fla", "score")})
                if hindsight:  # where the batch's own episodes came close: ELAI's scores learn to rank them
                    present = minibatch["agents_valid"][..., -1].bool() & minibatch[KNOWN_KEY][..., None]
                    bce = score_bce(policy_inputs["scores"], minibatch[TARGET_KEY], present)
                    actor_terms["hindsight_score"] = ppo.hindsight_score_coeff * bce
                    loss = loss + actor_terms["hindsight_score"]
                    terms["hindsight_bce"] = bce.detach()
                if ac.refinement.learned_gaps and ppo.gap_coeff > 0:  # the scene's gaps: a target, never an input
                    predicted, true = ac.refinement.predicted_gaps(policy_inputs), minibatch[GAP_KEY].to(ratio.dtype)
                    gap_term = actor_terms["gaps"] = ppo.gap_coeff * nn.functional.smooth_l1_loss(predicted, true)
                    if ppo.gap_grad_norm <= 0:
                        loss = loss + gap_term
                    terms["gap_abs_error"] = (predicted.detach() - true).abs().mean()
                if ppo.unsafe_lane_coeff > 0:  # the lane-safety rule on the true gaps: a target, never executed
                    unsafe = unsafe_lanes(minibatch[LANE_KEY], minibatch[GAP_KEY])
                    mass = (lane_probabilities(dist) * unsafe).sum(-1)
                    actor_terms["unsafe_lane"] = ppo.unsafe_lane_coeff * -torch.log1p(
                        -mass.clamp(max=1.0 - 1e-6)).mean()
                    loss = loss + actor_terms["unsafe_lane"]
                    terms["unsafe_lane_mass"] = mass.detach().mean()
                if not first_step:  # which term drives the actor: gradient norm of each, once per update
                    first_step = _term_gradient_norms(actor_params, **actor_terms)
                    first_step["first_ratio_max_dev"] = float((ratio.detach() - 1).abs().max())
                with torch.no_grad():
                    terms.update(loss_policy=loss_policy.detach(), entropy=entropy.detach(),
                                 kl_prior=kl_prior.detach(), approx_kl=((ratio - 1) - log_ratio).mean(),
                                 clip_fraction=((ratio - 1).abs() > ppo.clip_epsilon).float().mean())

            if not torch.isfinite(loss):
                inputs.faults.fault("loss")  # never let a NaN reach the weights
                continue
            inputs.optimizer.zero_grad(set_to_none=True)
            gap_group = None
            if gap_term is not None and ppo.gap_grad_norm > 0:  # its own group: taken before the shared backward
                gap_params = [p for p in ac.refinement.gap_net.parameters() if p.requires_grad] + backbone_params
                gap_group = gap_params, torch.autograd.grad(gap_term, gap_params, retain_graph=True,
                                                            allow_unused=True)
            loss.backward()
            part_norms = _part_gradient_norms(ac) if backbone_params else {}
            actor_ok, actor_norm = finite_gradients(head_params, ppo.max_grad_norm_actor)
            backbone_ok, backbone_norm = finite_gradients(backbone_params, ppo.max_grad_norm_backbone)
            critic_ok, critic_norm = finite_gradients(critic_params, ppo.max_grad_norm_critic)
            if gap_group is not None:
                gap_ok, part_norms["grad_norm_gap_group"] = _add_clipped(*gap_group, ppo.gap_grad_norm)
                actor_ok = actor_ok and gap_ok
            if not (actor_ok and backbone_ok and critic_ok):
                inputs.optimizer.zero_grad(set_to_none=True)  # a finite loss can still back-propagate inf * 0
                inputs.faults.fault("grad")
                continue
            inputs.faults.ok()
            inputs.optimizer.step()
            steps += 1
            terms.update(grad_norm_actor=actor_norm, grad_norm_critic=critic_norm, **part_norms)
            if backbone_params:
                terms["grad_norm_backbone"] = backbone_norm
            for key, value in terms.items():
                sums[key] = sums.get(key, 0.0) + float(value)
    means = {key: value / steps for key, value in sums.items()} if steps else {}
    return {**means, **first_step, "gradient_steps": float(steps)}


def _policy_inputs(ac: FocalADActorCritic, states: TensorDictBase, extra: tuple[str, ...] = ()):
    """What the policy reads at ``states``: the live backbone's outputs (and the ``extra`` ones) when it learns,
    else the cached ones."""
    return ac.features(states, extra) if ac.backbone_learns else states


def _add_clipped(params: list[torch.nn.Parameter], grads, max_norm: float) -> tuple[bool, float]:
    """Add ``grads`` (one per param, None where unused), scaled to norm ≤ ``max_norm``, into ``params``' .grad;
    (finite?, pre-clip norm)."""
    pairs = [(p, g) for p, g in zip(params, grads, strict=True) if g is not None]
    norm = torch.sqrt(sum((g.square().sum() for _, g in pairs), torch.tensor(0.0)))
    if not torch.isfinite(norm):
        return False, float(norm)
    scale = min(1.0, max_norm / (float(norm) + 1e-6))
    for p, g in pairs:
        p.grad = g * scale if p.grad is None else p.grad + g * scale
    return True, float(norm)


def _part_gradient_norms(ac: FocalADActorCritic) -> dict[str, float]:
    """{"grad_norm_<part>": ‖∇‖} of each learning backbone part, before clipping."""
    norms = {}
    for part, params in ac.backbone_parameters().items():
        grads = [p.grad.square().sum() for p in params if p.grad is not None]
        norms[f"grad_norm_{part}"] = float(torch.stack(grads).sum().sqrt()) if grads else 0.0
    return norms


def _term_gradient_norms(params: list[torch.nn.Parameter], **terms: torch.Tensor) -> dict[str, float]:
    """{"grad_norm_<term>": ‖∂term/∂params‖} without touching ``.grad``."""
    norms = {}
    for name, term in terms.items():
        grads = torch.autograd.grad(term, params, retain_graph=True, allow_unused=True)
        norms[f"grad_norm_{name}"] = float(torch.sqrt(sum((g.square().sum() for g in grads if g is not None),
                                                          torch.tensor(0.0))))
    return norms
