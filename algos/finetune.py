"""PPO fine-tuning of a pretrained FocalAD over what it executes (``focalad-rl finetune``: commands/finetune.py).

The story, top to bottom:

1. load the pretrained checkpoint and put a fresh refinement head (the actor: the executed plan's acceleration,
   optionally its lateral offset, the plan-mode logits and a lane choice; mean 0 = the pretrained plan) and a
   critic on its ELAI features beside it (``algos/actor.py``); ``ppo.head.train`` says which parts learn (the
   head, and any of FocalAD's encoder, ELAI and planner), the rest stay frozen;
2. keep a frozen copy of the fresh head (and, when the backbone learns, of the pretrained network) as the prior
   (``algos/prior.py``); with ``ppo.anchor_coeff`` > 0, nominal dataset states where the policy is held to it
   (``algos/anchor.py``); with ``ppo.bc_coeff`` > 0 and a learning backbone, pretraining's loss on dataset
   samples (``algos/imitation_term.py``);
3. one Adam group per part — head, log σ, critic, each learning backbone part — each with its own learning rate
   and schedule;
4. build the mixture envs (curriculum: the adversarial share ramps 0.1 → 0.9; optional online adversary pool)
   and the ``ppo.collector`` backend that steps them;
5. for each collected batch: cache the backbone's outputs for the next states (and the pretrained network's for
   the prior when the backbone learns), with ``ppo.hindsight_score_coeff`` > 0 label ELAI's score targets from
   the batch's own next 6 s (``algos/hindsight.py``), normalise rewards, GAE; the first
   ``critic_warmup_iters`` batches fit only the critic, on λ = 1 Monte-Carlo targets re-estimated as it learns;
   afterwards ``ppo_update`` (``algos/ppo_update.py``); adapt the KL coefficient;
6. log return, failure rate, explained variance (before the update), KL to the prior, clip fraction, gradient
   norms per term, what the policy executes (mean acceleration, braking share), frames/s; every ``eval_every``
   iterations score the deterministic and the stochastic policy on held-out episodes; checkpoint.

Non-finite steps are skipped and counted (``algos/training_run.py``); SIGINT/SIGTERM finish the batch in hand,
write a checkpoint and exit 130/143 with the resume command. A resumed run continues weights, optimizer, return
statistics, KL coefficient, frame count and curriculum, not the simulators' mid-episode state.

    focalad-rl finetune --config configs/finetune.yaml --init pretrained/focalad-highway --out runs/finetune/x
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from focalad_rl.algos.actor import CHOICE_KEY, FocalADActorCritic, collection_policy, make_actor_critic
from focalad_rl.algos.adversary_pool import AdversaryPool, PoolConfig
from focalad_rl.algos.anchor import anchor_states
from focalad_rl.algos.collectors import make_collector
from focalad_rl.algos.finetune_env import env_factories
from focalad_rl.algos.hindsight import CRITICAL_KEY, KNOWN_KEY, write_hindsight_targets
from focalad_rl.algos.imitation_term import ImitationTerm
from focalad_rl.algos.ppo_config import PPOConfig
from focalad_rl.algos.ppo_update import (
    UpdateInputs,
    cache_next_features,
    estimate_advantages,
    explained_variance,
    ppo_update,
)
from focalad_rl.algos.prior import AdaptiveKLCoefficient, RefinementPrior
from focalad_rl.algos.return_scale import ReturnScale
from focalad_rl.algos.training_run import FaultCounter, resume_checkpoint
from focalad_rl.checkpoint import load_checkpoint, load_refinement, load_training_state, save_checkpoint
from focalad_rl.config import ConfigError, param
from focalad_rl.envs import SUITE_IDS
from focalad_rl.envs.config import check_env_section
from focalad_rl.envs.stock import PREFIX as STOCK_PREFIX
from focalad_rl.envs.stock import STOCK_CLASSES, STOCK_IDS, stock_env_id
from focalad_rl.evaluation.closed_loop import compare_closed_loop
from focalad_rl.evaluation.open_loop import CRITICAL_THRESHOLD
from focalad_rl.evaluation.policies import FocalADPolicy
from focalad_rl.losses.config import LossConfig
from focalad_rl.model.head_spec import HeadSpec
from focalad_rl.model.refinement import LANE_OPTIONS
from focalad_rl.process_setup import resolve_device, seed_everything
from focalad_rl.run_logs import training_logger
from focalad_rl.signals import GracefulStop

#: seeds of the held-out episodes scored during fine-tuning: outside training, validation, mining and the
#: standard evaluation range (500_000 …), so the suite's final numbers stay untouched by model selection
VALIDATION_SEED_BASE = 400_000
#: env keys the finetune section sets itself
OWN_ENV_KEYS = ("difficulty", "duration", "curriculum", "adversary_pool")
WARMUP_REFITS = 4  # critic warm-up: re-estimate the λ = 1 targets this many times per batch as the critic learns
BRAKING = -2.0  # m/s²: a refinement below this counts as braking in the logged braking share


@dataclass
class FinetuneConfig:
    """``focalad-rl finetune``: what to fine-tune on, and PPO's hyper-parameters."""

    env_id: str = param("focalad/adversarial-v0", choices=(*SUITE_IDS, *STOCK_IDS),
                        doc="the scenario mixture PPO trains in, or a stock highway-env id behind our interface "
                            "(focalad/stock-highway-fast-v0: its own traffic; no adversary, curriculum or pool)")
    difficulty: float = param(0.5, low=0.0, high=1.0, doc="adversary difficulty of the training episodes")
    difficulties: list[float] = param(default_factory=list,  # noqa: RUF009
                                      doc="a difficulty per training env, cycled over ppo.num_envs (e.g. [0.5, "
                                          "1.0]: half the envs each); empty: every env at `difficulty`, which "
                                          "also sets the in-training evaluation's")
    duration: float = param(15.0, low=1.0, high=300.0, doc="s per training episode")
    env: dict[str, Any] = param(default_factory=dict,  # noqa: RUF009
                                doc="further env config of the training envs (envs/config.py: reward weights, "
                                    "scenario_weights, …); difficulty and duration are set above")
    anchor_data: str = param("data/highway-lapses",
                             doc="dataset of the anchor's states and the imitation term's samples (ppo.anchor_coeff "
                                 "> 0, ppo.bc_coeff > 0)")
    anchor_split: str = param("nominal-train", doc="its split: expert driving in nominal traffic")
    imitation: LossConfig = field(default_factory=lambda: LossConfig(score=1.0, score_target="critical_or_leader"))
    ppo: PPOConfig = field(default_factory=PPOConfig)
    pool: PoolConfig = field(default_factory=PoolConfig)
    checkpoint_every: int = param(5, low=1, doc="batches between checkpoints")
    max_bad_steps: int = param(20, low=1, doc="abort after this many non-finite losses or gradients in a row")
    device: str = param("auto", choices=("auto", "cpu", "cuda"), doc="auto = cuda when available")
    threads: int = param(2, low=1, high=256, doc="torch CPU threads")
    progress: bool = param(True, doc="show a progress bar")

    def __post_init__(self) -> None:
        if self.stock is not None:  # highway-env's own env: its keys, checked when the env is built
            if self.pool.enabled or self.difficulties:
                raise ConfigError(f"finetune: env_id={self.env_id} has no adversary: set pool.enabled=false and "
                                  "difficulties=[] (the curriculum is ignored there)")
        else:  # the env layer's validator (ConfigError): a typo fails before any model loads or episode runs
            check_env_section(self.env, OWN_ENV_KEYS, "finetune")
        for value in self.difficulties:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
                raise ConfigError(f"finetune: difficulties: {value!r} is not a difficulty in [0.0, 1.0]")

    @property
    def stock(self) -> str | None:
        """The stock highway-env id of ``env_id`` (``highway-fast-v0``), None for our suite's ids."""
        return next((name for name in STOCK_CLASSES if stock_env_id(name) == self.env_id), None)

    def env_config(self) -> dict[str, Any]:
        """The training envs' config (before the curriculum and the pool are added); a stock env has no
        difficulty."""
        if self.stock is not None:
            return {**self.env, "duration": self.duration}
        return {**self.env, "difficulty": self.difficulty, "duration": self.duration}

    def eval_suites(self) -> tuple[str, ...]:
        """The closed-loop suites of the evaluation during training: the stock env, or our suite's default."""
        return (STOCK_PREFIX + self.stock,) if self.stock is not None else ("nominal", "adversarial")


def finetune(config: FinetuneConfig, run_dir, init: str, resume: bool = False) -> dict:
    """Run PPO and return the final metrics (also written to ``run_dir/metrics.json``)."""
    ppo = config.ppo
    seed_everything(ppo.seed, config.threads)
    device = resolve_device(config.device)
    last = run_dir.checkpoints / "last"
    start_from = resume_checkpoint(last) if resume else Path(init)

    # 1. the pretrained network with the refinement head that acts and the critic; head.train says what learns
    model, info, extra = load_checkpoint(start_from, map_location=device)
    if resume:
        init = info["meta"].get("init", init)
    actor_critic = make_actor_critic(model, ppo.head, ppo.value_hidden_dim)
    fine_tuned = load_refinement(model, info, extra)
    if fine_tuned is not None:  # continue from a fine-tuned head (a resume, or fine-tuning a fine-tuned model)
        _check_same_head(fine_tuned.spec, ppo.head, start_from, resume)
        actor_critic.refinement.load_state_dict(fine_tuned.state_dict())
        if "value_head.net.0.weight" in extra:
            actor_critic.value_head.load_state_dict({k.split(".", 1)[1]: v for k, v in extra.items()
                                                     if k.startswith("value_head.")})

    # 2. the prior: the head before the first update, on the pretrained network (a frozen copy when the backbone
    #    learns); the anchor's nominal states, where the policy stays the prior; the imitation term's samples
    pretrained = None
    if actor_critic.backbone_learns:
        pretrained = load_checkpoint(init, map_location=device)[0] if resume else model
    prior = RefinementPrior(actor_critic.refinement, pretrained)
    anchor = (anchor_states(actor_critic, config.anchor_data, config.anchor_split, ppo.anchor_samples, ppo.seed,
                            prior, ppo.anchor_max_criticality) if ppo.anchor_coeff > 0 else None)
    imitation = (ImitationTerm(config.anchor_data, config.anchor_split, ppo.bc_samples, ppo.bc_batch_size,
                               config.imitation, ppo.seed, device)
                 if ppo.bc_coeff > 0 and actor_critic.backbone_learns else None)

    # 3. optimiser (one group per part, each its own rate), return statistics, KL coefficient, counters
    groups = []  # head, log σ, critic first: the order a checkpoint's optimizer state was saved in
    gap_group = ppo.gap_lr > 0 and actor_critic.refinement.learned_gaps and "head" in actor_critic.trained_parts
    gap_params = list(actor_critic.refinement.gap_net.parameters()) if gap_group else []
    if "head" in actor_critic.trained_parts:
        gap_ids = {id(p) for p in gap_params}  # the gap net's tensors go to their own group, not the head's
        head_params = [p for p in actor_critic.actor_parameters() if id(p) not in gap_ids]
        groups += [("actor", head_params, ppo.lr), ("log_std", [actor_critic.refinement.log_std], ppo.log_std_lr)]
    groups.append(("critic", list(actor_critic.value_head.parameters()), ppo.critic_lr))
    part_lr = {"encoder": ppo.encoder_lr, "elai": ppo.elai_lr, "planner": ppo.planner_lr}
    groups += [(part, params, part_lr[part]) for part, params in actor_critic.backbone_parameters().items()]
    if gap_group:  # last, so the groups of a run without it keep their saved order
        groups.append(("gaps", gap_params, ppo.gap_lr))
    optimizer = torch.optim.Adam([{"name": name, "params": params, "lr": lr, "base_lr": lr,
                                   "constant": name == "gaps"} for name, params, lr in groups])
    return_scale = ReturnScale(ppo.num_envs, ppo.gamma) if ppo.normalize_returns else None
    kl_coeff = AdaptiveKLCoefficient(ppo.kl_coeff, ppo.kl_target)
    frames_done, iteration, history, evaluations, skipped = 0, 0, [], [], {}
    if resume:
        state = load_training_state(start_from)
        saved = [group.get("name") for group in state["optimizer"]["param_groups"]]
        if saved != [name for name, _, _ in groups]:
            raise ConfigError(f"finetune: --resume with optimiser groups {[name for name, _, _ in groups]}, but "
                              f"{start_from} was trained with {saved}: resume with the same ppo.head.train and "
                              "ppo.gap_lr, or start a new run from it with --init")
        optimizer.load_state_dict(state["optimizer"])
        prior.load_state_dict(state["prior"])
        if return_scale is not None:
            return_scale.load_state_dict(state["return_scale"])
        kl_coeff.value = float(state["kl_coeff"])
        frames_done, iteration = int(state["frames"]), int(state["iteration"])
        history, evaluations, skipped = list(state["history"]), list(state["evaluations"]), state["skipped"]
        print(f"finetune: resuming at {frames_done} frames (iteration {iteration}) from {start_from}")
    remaining = ppo.total_frames - frames_done
    if remaining <= 0 and resume and run_dir.metrics_path.is_file():
        # the resume landed on a finished checkpoint: keep its metrics.json (real speed), do not rewrite it
        return {**json.loads(run_dir.metrics_path.read_text()), "already_finished": True}
    if remaining <= 0:
        raise ConfigError(f"finetune: the run already has {frames_done} >= total_frames={ppo.total_frames}; "
                          "raise ppo.total_frames to train on")
    faults = FaultCounter("finetune", config.max_bad_steps, last, skipped)
    meta = {"command": "finetune", "init": str(init), "env_id": config.env_id, "seed": ppo.seed,
            "head": ppo.head.to_dict(), "executes": "deterministic: argmax mode, mean refinement"}

    # 4. envs and the collector
    pool = None  # adversaries mined against the current policy (algos/adversary_pool.py)
    if config.pool.enabled:
        pool = AdversaryPool(config.pool, run_dir.root / "pool", config.duration, config.env_id)
        pool.refresh(model, iteration, extra_modules={"refinement": actor_critic.refinement},
                     meta={"head": ppo.head.to_dict()})
    factories = env_factories(config.env_id, {**config.env_config(), **(pool.env_config() if pool else {})},
                              ppo.num_envs, curriculum=asdict(ppo.curriculum) if config.stock is None else None,
                              frames_done=frames_done,
                              total_frames=ppo.total_frames, difficulties=config.difficulties)
    collector = make_collector(ppo, factories, collection_policy(actor_critic, ppo.hold_decisions,
                                                                 ppo.hold_mode_decisions),
                               total_frames=remaining,
                               seed=ppo.seed + iteration, device=device)  # single | multisync | ray
    logger = training_logger(run_dir, "finetune")

    # 5. collect → advantages → update
    started, frames_at_start = time.perf_counter(), frames_done
    bar = tqdm(total=ppo.total_frames, initial=frames_done, desc="finetune", unit="frame",
               disable=not config.progress)

    def save() -> None:
        save_checkpoint(last, model, meta={**meta, "frames": frames_done, "iteration": iteration},
                        extra_modules={"refinement": actor_critic.refinement, "value_head": actor_critic.value_head},
                        training_state={"optimizer": optimizer.state_dict(), "prior": prior.state_dict(),
                                        "return_scale": return_scale.state_dict() if return_scale else None,
                                        "kl_coeff": kl_coeff.value, "frames": frames_done, "iteration": iteration,
                                        "history": history, "evaluations": evaluations,
                                        "skipped": dict(faults.skipped)})

    with GracefulStop() as stop:
        try:
            for batch in collector:
                progress = frames_done / ppo.total_frames
                for group in optimizer.param_groups:  # every group decays from its own base rate (or holds it)
                    group["lr"] = group["base_lr"] if group.get("constant") else ppo.learning_rate(
                        progress, base=group["base_lr"])
                warming_up = iteration < ppo.critic_warmup_iters
                cache_next_features(batch, actor_critic)
                if ppo.hindsight_score_coeff > 0 and actor_critic.scores_learn:  # from the batch's own futures
                    write_hindsight_targets(batch, config.imitation.score_target)
                if actor_critic.backbone_learns:  # the pretrained network's outputs, once per batch
                    prior.cache(batch)
                if return_scale is not None:
                    return_scale.update(batch["next", "reward"].squeeze(-1), batch["next", "done"].squeeze(-1))
                lmbda = 1.0 if warming_up else ppo.gae_lambda  # warm-up: Monte-Carlo returns of the prior
                estimate_advantages(batch, actor_critic, ppo.gamma, lmbda, return_scale)
                ev_before = explained_variance(batch)
                inputs = UpdateInputs(batch.reshape(-1), actor_critic, prior, optimizer, ppo, kl_coeff.value,
                                      faults, train_actor=not warming_up, epochs=ppo.epochs,
                                      anchor=anchor if frames_done >= ppo.anchor_from_frames else None,
                                      imitation=imitation)
                if warming_up:  # the targets bootstrap from the critic itself: re-estimate as it learns
                    for _ in range(WARMUP_REFITS):
                        inputs.epochs = max(1, ppo.critic_warmup_epochs // WARMUP_REFITS)
                        stats = ppo_update(inputs)
                        estimate_advantages(batch, actor_critic, ppo.gamma, lmbda, return_scale)
                else:
                    stats = ppo_update(inputs)
                    kl_coeff.update(stats.get("kl_prior", float("nan")))
                collector.update_policy_weights_()  # workers of multisync/ray act with the new weights
                frames_done += batch.numel()
                iteration += 1
                bar.update(batch.numel())
                if pool is not None:
                    pool.poll()  # a finished background refresh joins the pool for the next batch
                if pool is not None and pool.due(iteration):
                    refresh = pool.refresh_in_background if config.pool.background else pool.refresh
                    refresh(model, iteration, extra_modules={"refinement": actor_critic.refinement},
                            meta={"head": ppo.head.to_dict()})

                # 6. log, evaluate, checkpoint
                record = {"iteration": iteration, "frames": frames_done, "warmup": warming_up,
                          "adversarial_share": ppo.curriculum.adversarial_share(progress),
                          "frames_per_s": (frames_done - frames_at_start) / max(time.perf_counter() - started, 1e-9),
                          "batch": batch.numel(), **_episode_stats(batch), **_hindsight_stats(batch),
                          **_executed_stats(batch, actor_critic.refinement), **stats,
                          "explained_variance": ev_before, "kl_coeff": kl_coeff.value,
                          "return_std": return_scale.std if return_scale else 1.0,
                          "log_std": [float(v) for v in actor_critic.refinement.log_std.detach()],
                          "lr": {g["name"]: g["lr"] for g in optimizer.param_groups},
                          "skipped_steps": faults.total, **(pool.stats() if pool else {})}
                finished = frames_done >= ppo.total_frames
                if not warming_up and (finished or (ppo.eval_every and iteration % ppo.eval_every == 0)):
                    evaluations.append(evaluate_during_training(actor_critic, config, iteration, frames_done))
                    record.update({f"eval_{k}": v for k, v in evaluations[-1].items()
                                   if k not in ("iteration", "frames")})
                history.append(record)
                for key, value in record.items():
                    if isinstance(value, (int, float)) and key not in ("iteration", "frames"):
                        logger.log_scalar(f"train/{key}", float(value), step=frames_done)
                bar.set_postfix(ret=f"{record['episode_return']:.2f}", fail=f"{record['failure_rate']:.2f}",
                                ev=f"{ev_before:.2f}")
                if iteration % config.checkpoint_every == 0 or finished or stop.requested:
                    save()
                if stop.requested:
                    break
        except RuntimeError:
            # Ctrl-C also reaches spawned env workers, which die; the weights are those of the last whole update
            if not stop.requested:
                raise
            save()
        finally:
            bar.close()
            collector.shutdown()
            if pool is not None:
                if not stop.requested:
                    pool.poll(wait=True)  # the last background refresh still joins pool.json
                pool.close()
    wall = time.perf_counter() - started
    metrics = {"command": "finetune", "frames": frames_done, "iterations": iteration, "wall_s": wall,
               "frames_per_s": history[-1]["frames_per_s"] if history else 0.0, "history": history,
               "evaluations": evaluations, "init": str(init), "config": asdict(config),
               "skipped_steps": faults.total, "skipped": dict(faults.skipped)}
    if stop.requested:  # not finished: no metrics.json, the caller prints how to resume
        return {**metrics, "stopped": stop.signal_name, "exit_code": stop.exit_code}
    run_dir.write_metrics(metrics)
    return metrics


def _check_same_head(stored: HeadSpec, configured: HeadSpec, source, resume: bool) -> None:
    """``ConfigError`` in one line when the checkpoint's head cannot continue as the ppo.head section says: another
    architecture, or (on a resume) other trainable parts, whose optimiser state and prior would not match."""
    if stored.architecture() != configured.architecture():
        differ = sorted(k for k, v in configured.architecture().items() if stored.architecture().get(k) != v)
        raise ConfigError(f"finetune: {source}'s head differs from ppo.head in {', '.join(differ)} "
                          f"(stored {[stored.architecture().get(k) for k in differ]}, configured "
                          f"{[configured.architecture()[k] for k in differ]})")
    if resume and stored.trained_parts() != configured.trained_parts():
        raise ConfigError(f"finetune: --resume with ppo.head.train={list(configured.trained_parts())}, but "
                          f"{source} was trained with {list(stored.trained_parts())}: resume with the same parts, "
                          "or start a new run from it with --init")


def evaluate_during_training(actor_critic: FocalADActorCritic, config: FinetuneConfig, iteration: int,
                             frames: int) -> dict[str, Any]:
    """Failure rate of the deterministic and of the stochastic policy on ``eval_episodes`` held-out episodes per
    scenario (seeds from :data:`VALIDATION_SEED_BASE`, the training difficulty), in this process."""
    model, head = actor_critic.model, actor_critic.refinement
    policies = [FocalADPolicy.from_modules(model, head, "deterministic"),
                FocalADPolicy.from_modules(model, head, "stochastic", stochastic=True, seed=iteration)]
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one scene at a time: more threads only add overhead
    try:
        result = compare_closed_loop(policies, suites=config.eval_suites(),
                                     episodes_per_scenario=config.ppo.eval_episodes,
                                     seed_base=VALIDATION_SEED_BASE, difficulty=config.difficulty,
                                     duration=config.duration, workers=1)
    finally:
        torch.set_num_threads(threads)
    out: dict[str, Any] = {"iteration": iteration, "frames": frames}
    for name, entry in result["policies"].items():
        table = entry["table"]
        out[f"{name}_failure_rate"] = float(table["all"]["failure"]["rate"])
        out[f"{name}_episodes"] = int(table["all"]["n"])
        for scenario, row in table["scenarios"].items():
            out[f"{name}_failure_{scenario}"] = float(row["failure"]["rate"])
    return out


def _hindsight_stats(batch) -> dict:
    """{"hindsight_labelled": share of the batch's decisions labelled, "hindsight_critical": share of those where
    some agent came critically close (label ≥ CRITICAL_THRESHOLD, the top-k recall's)} when the hindsight score term is on, else {}."""
    if batch.get(CRITICAL_KEY, None) is None:
        return {}
    known = batch[KNOWN_KEY]
    critical = (batch[CRITICAL_KEY].max(-1).values >= CRITICAL_THRESHOLD) & known
    return {"hindsight_labelled": float(known.float().mean()),
            "hindsight_critical": float(critical.sum() / known.sum().clamp(min=1))}


def _episode_stats(batch) -> dict:
    """Return, failure and collision rates of the episodes that ended in this batch (nan when none ended)."""
    done = batch["next", "done"].squeeze(-1)
    if not done.any():
        return {"episode_return": float("nan"), "failure_rate": float("nan"), "collision_rate": float("nan"),
                "other_failure_rate": float("nan"), "episodes": 0}
    failed = batch["next", "terminated"].squeeze(-1)[done]  # any ending but the time limit
    crashed = batch["next", "crashed"].squeeze(-1)[done]
    return {"episode_return": float(batch["next", "episode_reward"].squeeze(-1)[done].mean()),
            "failure_rate": float(failed.float().mean()), "collision_rate": float(crashed.float().mean()),
            "other_failure_rate": float((failed & ~crashed).float().mean()),  # off-road, mostly
            "episodes": int(done.sum())}


def _executed_stats(batch, head) -> dict:
    """What the policy executed: mean refinement per dimension (for an executed-segment policy, the acceleration
    its segment adds to its own plan, 2 (x1 − plan x1) m/s²), braking share, plan-mode frequencies and, for a
    lane-changing head, the share of decisions that change lane left and right."""
    choice = batch[CHOICE_KEY].reshape(-1, batch[CHOICE_KEY].shape[-1])
    modes, lanes, rest = head.split_choice(choice)
    if head.spec.action == "executed":
        plan = batch["plan_traj"].reshape(choice.shape[0], *batch["plan_traj"].shape[-3:])
        plan_x1 = plan[torch.arange(choice.shape[0]), modes, 1, 0]
        refinements = {"acceleration": 2.0 * (rest[:, 2] - plan_x1)}  # ½ a t² at t = 1 s
    else:
        refinements = {dim: rest[:, i] for i, dim in enumerate(head.dims)}
    out = {f"executed_{dim}": float(value.mean()) for dim, value in refinements.items()}
    if "acceleration" in refinements:
        out["braking_share"] = float((refinements["acceleration"] < BRAKING).float().mean())
    out["mode_frequencies"] = torch.bincount(modes, minlength=head.plan_modes).float().div(modes.numel()).tolist()
    if lanes is not None:
        for index, name in enumerate(LANE_OPTIONS[1:], start=1):
            out[f"lane_{name}_share"] = float((lanes == index).float().mean())
    return out
