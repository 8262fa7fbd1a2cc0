"""``focalad-rl finetune``: PPO fine-tuning of a pretrained FocalAD in the adversarial suite, keeping the prior.

The story, top to bottom (torchrl's sota PPO layout):

1. load the pretrained checkpoint and wrap it as an actor-critic (exact PlanDistribution actor, ELAI value head);
2. freeze a copy as the imitation prior; open the expert dataset for the auxiliary imitation loss;
3. build the mixture envs (curriculum: the adversarial share ramps 0.1 → 0.9 over the first half) and the
   ``ppo.collector`` backend that steps them (single process, worker processes or Ray actors);
4. for each collected batch: GAE → minibatch epochs of ClipPPOLoss + KL-to-prior + imitation loss →
   clipped Adam step (the first ``critic_warmup_iters`` batches train only the critic);
5. log return, collision rate, KL to the prior, clip fraction, explained variance, frames/s; checkpoint.

A minibatch whose loss or gradient is not finite is skipped and counted (``skipped_steps``); ``max_bad_steps``
of them in a row abort the run, the last checkpoint untouched. SIGINT/SIGTERM finish the batch in hand, write a
checkpoint and exit 130/143 with the resume command. A resumed run continues weights, optimizer, frame count and
curriculum, but not the simulators' mid-episode state, so it is not bit-identical (docs/reliability.md).

    focalad-rl finetune --config configs/finetune.yaml --init pretrained/focalad-highway --out runs/finetune/x
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch
from tqdm import tqdm

from focalad_rl.algos.adversary_pool import AdversaryPool, PoolConfig
from focalad_rl.algos.finetune_env import env_factories
from focalad_rl.algos.ppo_config import PPOConfig
from focalad_rl.algos.prior import ImitationPrior, auxiliary_imitation_loss, kl_to_prior
from focalad_rl.config import ConfigError, param
from focalad_rl.envs import SUITE_IDS
from focalad_rl.runtime import resolve_device, seed_everything
from focalad_rl.signals import GracefulStop, resume_command, stop_message


@dataclass
class FinetuneConfig:
    """``focalad-rl finetune``: what to fine-tune on, and PPO's hyper-parameters."""

    env_id: str = param("focalad/adversarial-v0", choices=SUITE_IDS, doc="the scenario mixture PPO trains in")
    difficulty: float = param(0.5, low=0.0, high=1.0, doc="adversary difficulty of the training episodes")
    duration: float = param(15.0, low=1.0, high=300.0, doc="s per training episode")
    ppo: PPOConfig = field(default_factory=PPOConfig)
    pool: PoolConfig = field(default_factory=PoolConfig)
    data: str = param("data/highway", doc="expert dataset for the auxiliary imitation loss")
    imitation_split: str = param("nominal-train", doc="split the imitation batches come from")
    imitation_batch_size: int = param(32, low=1, doc="expert samples per imitation step")
    checkpoint_every: int = param(5, low=1, doc="batches between checkpoints")
    max_bad_steps: int = param(20, low=1, doc="abort after this many non-finite losses or gradients in a row")
    device: str = param("auto", choices=("auto", "cpu", "cuda"), doc="auto = cuda when available")
    threads: int = param(2, low=1, high=256, doc="torch CPU threads")
    progress: bool = param(True, doc="show a progress bar")


CONFIG = FinetuneConfig


def add_arguments(parser) -> None:
    parser.add_argument("--init", default="pretrained/focalad-highway", help="pretrained checkpoint directory")
    parser.add_argument("--resume", action="store_true", help="continue from the run's checkpoints/last")


def run(args, config: FinetuneConfig, run_dir) -> int:
    try:
        metrics = finetune(config, run_dir, init=args.init, resume=args.resume)
    except FloatingPointError as err:  # the run gave up on NaNs; the message names the intact checkpoint
        print(f"error: {err}", file=sys.stderr)
        return 1
    if metrics.get("stopped"):
        print(stop_message("finetune", metrics["stopped"], run_dir.checkpoints / "last",
                           f"iteration {metrics['iterations']} ({metrics['frames']} frames)",
                           resume_command("finetune", run_dir.root, "--init", str(args.init))), file=sys.stderr)
        return metrics["exit_code"]
    if metrics.get("already_finished"):
        print(f"finetune: {run_dir.root} already finished {metrics['frames']} frames; nothing to resume, "
              f"{run_dir.metrics_path} kept")
        return 0
    print(f"finetune: {metrics['frames']} frames in {metrics['wall_s']:.0f} s "
          f"({metrics['frames_per_s']:.1f} frames/s); checkpoint {run_dir.checkpoints / 'last'}")
    return 0


def finetune(config: FinetuneConfig, run_dir, init: str, resume: bool = False) -> dict:
    """Run PPO and return the final metrics (also written to ``run_dir/metrics.json``)."""
    from torchrl.objectives import ClipPPOLoss
    from torchrl.objectives.value import GAE

    from focalad_rl.algos.actor import make_actor_critic
    from focalad_rl.algos.collectors import make_collector
    from focalad_rl.checkpoint import load_checkpoint, load_training_state

    ppo = config.ppo
    seed_everything(ppo.seed, config.threads)
    device = resolve_device(config.device)
    last = run_dir.checkpoints / "last"
    previous = last.with_name(last.name + ".prev")
    if resume and not last.exists() and previous.exists():  # a kill hit between the renames of a checkpoint swap
        last = previous
    start_from = last if resume else Path(init)
    if resume and not last.exists():
        raise ConfigError(f"--resume: no checkpoint at {last}")

    # 1. the pretrained network as an actor-critic
    model, info, extra = load_checkpoint(start_from, map_location=device)
    actor_critic = make_actor_critic(model, init_log_std=ppo.init_log_std,
                                     critic_trains_backbone=ppo.critic_trains_backbone).to(device)
    policy, critic = actor_critic.get_policy_operator(), actor_critic.get_value_operator()
    if extra:  # a fine-tuning checkpoint also carries σ and the value head
        actor_critic.load_state_dict({k.split(".", 1)[1]: v for k, v in extra.items()}, strict=False)
    model.eval()  # dropout off for collection and loss: train-mode dropout alone moves the PPO ratio off 1

    # 2. the imitation prior (always the *pretrained* policy) and the expert data
    prior_model, _, _ = load_checkpoint(info["meta"].get("init", init) if resume else init, map_location=device)
    prior = ImitationPrior(make_actor_critic(prior_model, init_log_std=ppo.init_log_std).to(device)
                           .get_policy_operator())
    expert = None
    if ppo.imitation_coeff > 0:
        from focalad_rl.data.dataset import open_split

        expert = open_split(config.data, config.imitation_split, verify=False)

    # 3. optimiser, counters, env, collector
    loss_module = ClipPPOLoss(policy, critic, clip_epsilon=ppo.clip_epsilon, entropy_coeff=ppo.entropy_coeff,
                              critic_coeff=ppo.critic_coeff, normalize_advantage=True)
    advantage = GAE(gamma=ppo.gamma, lmbda=ppo.gae_lambda, value_network=critic, average_gae=False,
                    deactivate_vmap=True)  # vmap has no CPU batching rule for FocalAD's attention
    critic_params = list(actor_critic.module[2].parameters())
    critic_ids = {id(p) for p in critic_params}
    actor_params = [p for p in loss_module.parameters() if id(p) not in critic_ids]
    optimizer = torch.optim.Adam([{"params": actor_params, "lr": ppo.lr, "base_lr": ppo.lr},
                                  {"params": critic_params, "lr": ppo.critic_lr, "base_lr": ppo.critic_lr}])
    frames_done, iteration, history = 0, 0, []
    if resume:
        state = load_training_state(last)
        optimizer.load_state_dict(state["optimizer"])
        frames_done, iteration, history = int(state["frames"]), int(state["iteration"]), list(state["history"])
        print(f"finetune: resuming at {frames_done} frames (iteration {iteration}) from {last}")
    remaining = ppo.total_frames - frames_done
    if remaining <= 0 and resume and run_dir.metrics_path.is_file():
        # the resume landed on a finished checkpoint: keep its metrics.json (real speed), do not rewrite it
        return {**json.loads(run_dir.metrics_path.read_text()), "already_finished": True}
    if remaining <= 0:
        raise ConfigError(f"finetune: the run already has {frames_done} >= total_frames={ppo.total_frames}; "
                          "raise ppo.total_frames to train on")
    pool = None  # adversaries mined against the current policy (algos/adversary_pool.py)
    if config.pool.enabled:
        pool = AdversaryPool(config.pool, run_dir.root / "pool", config.duration, config.env_id)
        pool.refresh(model, iteration)
    factories = env_factories(config.env_id, {"difficulty": config.difficulty, "duration": config.duration,
                                              **(pool.env_config() if pool else {})},
                              ppo.num_envs, model.config.plan_modes, curriculum=asdict(ppo.curriculum),
                              frames_done=frames_done, total_frames=ppo.total_frames)
    collector = make_collector(ppo, factories, policy, total_frames=remaining, seed=ppo.seed + iteration,
                               device=device)  # single | multisync | ray (algos/collectors.py)
    logger = run_dir.logger("finetune")
    imitation_gen = torch.Generator().manual_seed(ppo.seed + iteration)
    meta = {"command": "finetune", "init": str(init), "env_id": config.env_id, "seed": ppo.seed}

    # 4. collect → advantage → epochs of minibatch updates
    started, frames_at_start = time.perf_counter(), frames_done
    faults = {"in_a_row": 0, "total": sum(int(h.get("skipped_steps", 0)) for h in history)}
    bar = tqdm(total=ppo.total_frames, initial=frames_done, desc="finetune", unit="frame",
               disable=not config.progress)
    last = run_dir.checkpoints / "last"  # saves always go to `last`, also after resuming from `last.prev`
    with GracefulStop() as stop:
        try:
            for batch in collector:
                progress = frames_done / ppo.total_frames
                for group in optimizer.param_groups:
                    group["lr"] = ppo.learning_rate(progress)
                warming_up = iteration < ppo.critic_warmup_iters
                with torch.no_grad():
                    advantage(batch)
                flat = batch.reshape(-1)
                stats = _update(flat, loss_module, optimizer, ppo, prior, policy, model, expert, imitation_gen,
                                config.imitation_batch_size, warming_up, faults, config.max_bad_steps, last)
                collector.update_policy_weights_()  # workers of multisync/ray act with the new weights
                frames_done += flat.numel()
                iteration += 1
                bar.update(flat.numel())
                if pool is not None and pool.due(iteration):
                    pool.refresh(model, iteration)

                # 5. log and checkpoint
                record = {"iteration": iteration, "frames": frames_done, "warmup": warming_up,
                          "adversarial_share": ppo.curriculum.adversarial_share(progress),
                          "frames_per_s": (frames_done - frames_at_start)
                          / max(time.perf_counter() - started, 1e-9),
                          "batch": flat.numel(),
                          **_episode_stats(flat), **stats, "explained_variance": _explained_variance(flat),
                          **(pool.stats() if pool else {})}
                history.append(record)
                for key, value in record.items():
                    if isinstance(value, (int, float)) and key not in ("iteration", "frames"):
                        logger.log_scalar(f"train/{key}", float(value), step=frames_done)
                bar.set_postfix(ret=f"{record['episode_return']:.2f}", col=f"{record['collision_rate']:.2f}",
                                kl=f"{record['kl_prior']:.3f}")
                if iteration % config.checkpoint_every == 0 or frames_done >= ppo.total_frames or stop.requested:
                    _save(last, model, actor_critic, optimizer, frames_done, iteration, history, meta)
                if stop.requested:
                    break
        except RuntimeError:
            # Ctrl-C also reaches spawned env workers, which die; the weights are those of the last whole update
            if not stop.requested:
                raise
            _save(last, model, actor_critic, optimizer, frames_done, iteration, history, meta)
        finally:
            bar.close()
            collector.shutdown()
    wall = time.perf_counter() - started
    metrics = {"command": "finetune", "frames": frames_done, "iterations": iteration, "wall_s": wall,
               "frames_per_s": record["frames_per_s"] if history else 0.0, "history": history,
               "init": str(init), "config": asdict(config), "skipped_steps": faults["total"]}
    if stop.requested:  # not finished: no metrics.json, the caller prints how to resume
        return {**metrics, "stopped": stop.signal_name, "exit_code": stop.exit_code}
    run_dir.write_metrics(metrics)
    return metrics


def _update(flat, loss_module, optimizer, ppo: PPOConfig, prior, policy, model, expert, generator,
            imitation_batch: int, warming_up: bool, faults: dict, max_bad_steps: int, last: Path) -> dict:
    """``ppo.epochs`` passes of shuffled minibatches; returns the batch's mean loss statistics.

    ``faults`` ({"in_a_row", "total"}) counts skipped non-finite steps across batches; ``max_bad_steps`` in a
    row raise ``FloatingPointError``.
    """
    sums: dict[str, float] = {}
    steps = 0
    clip = ppo.max_grad_norm if ppo.max_grad_norm > 0 else math.inf  # inf: measure the norm, never clip
    for _ in range(ppo.epochs):
        order = torch.randperm(flat.numel())
        for start in range(0, flat.numel() - ppo.minibatch_size + 1, ppo.minibatch_size):
            minibatch = flat[order[start:start + ppo.minibatch_size]]
            out = loss_module(minibatch)
            loss = out["loss_critic"]
            kl = kl_to_prior(policy, prior, minibatch).mean()
            terms = {"loss_critic": out["loss_critic"].item(), "kl_prior": kl.item(),
                     "clip_fraction": out["clip_fraction"].item(), "kl_approx": out["kl_approx"].item()}
            if not warming_up:  # a fresh critic's advantages are noise: train it alone first
                loss = loss + out["loss_objective"] + out.get("loss_entropy", 0.0) + ppo.kl_coeff * kl
                terms["loss_objective"] = out["loss_objective"].item()
                if expert is not None:
                    index = torch.randint(len(expert), (imitation_batch,), generator=generator)
                    imitation = auxiliary_imitation_loss(model, expert[index], ppo.imitation_coeff)
                    loss = loss + imitation["loss_imitation"]
                    terms["imitation"] = float(imitation["imitation_total"])
            fault = None
            if not torch.isfinite(loss):
                fault = "skipped_loss"  # never let a NaN reach the weights
            else:
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if not torch.isfinite(torch.nn.utils.clip_grad_norm_(loss_module.parameters(), clip)):
                    fault = "skipped_grad"  # a finite loss can still back-propagate inf * 0 = NaN
                    optimizer.zero_grad(set_to_none=True)
            if fault is not None:
                sums["skipped_steps"] = sums.get("skipped_steps", 0.0) + 1
                sums[fault] = sums.get(fault, 0.0) + 1
                faults["in_a_row"] += 1
                faults["total"] += 1
                if faults["in_a_row"] >= max_bad_steps:
                    raise FloatingPointError(
                        f"finetune: {faults['in_a_row']} non-finite losses/gradients in a row ({faults['total']} "
                        f"skipped in all); last good checkpoint: {last if last.exists() else 'none yet'}")
                continue
            faults["in_a_row"] = 0
            optimizer.step()
            steps += 1
            for key, value in terms.items():
                sums[key] = sums.get(key, 0.0) + value
    counts = ("skipped_steps", "skipped_loss", "skipped_grad")
    means = {k: v / max(steps, 1) for k, v in sums.items() if k not in counts}
    means.update({k: sums.get(k, 0.0) for k in counts})
    means.setdefault("kl_prior", 0.0)
    return means


def _episode_stats(flat) -> dict:
    """Mean return and collision rate of the episodes that ended in this batch (nan when none ended)."""
    done = flat["next", "done"].squeeze(-1)
    if not done.any():
        return {"episode_return": float("nan"), "collision_rate": float("nan"), "episodes": 0}
    returns = flat["next", "episode_reward"].squeeze(-1)[done]
    crashed = flat["next", "crashed"].squeeze(-1)[done].float()
    return {"episode_return": float(returns.mean()), "collision_rate": float(crashed.mean()),
            "episodes": int(done.sum())}


def _explained_variance(flat) -> float:
    """1 − Var(target − V) / Var(target): how much of the return the critic explains."""
    target, value = flat["value_target"].flatten(), flat["state_value"].flatten()
    var = target.var()
    return float(1 - (target - value).var() / var) if var > 0 else float("nan")


def _save(directory: Path, model, actor_critic, optimizer, frames: int, iteration: int, history: list,
          meta: dict) -> None:
    from focalad_rl.checkpoint import save_checkpoint

    heads = {"policy_head": actor_critic.module[1], "value_head": actor_critic.module[2]}
    plain = [{k: (float(v) if isinstance(v, (int, float)) else v) for k, v in h.items()} for h in history]
    save_checkpoint(directory, model, meta={**meta, "frames": frames, "iteration": iteration},
                    extra_modules={"actor_critic": _Heads(heads)},
                    training_state={"optimizer": optimizer.state_dict(), "frames": frames, "iteration": iteration,
                                    "history": plain})


class _Heads(torch.nn.Module):
    """The policy and value heads under the names ``actor_critic.module.{1,2}`` use, for one state dict."""

    def __init__(self, heads: dict):
        super().__init__()
        self.module = torch.nn.ModuleDict({"1": heads["policy_head"], "2": heads["value_head"]})
