"""``focalad-rl pretrain``: imitation pretraining of FocalAD on logged expert episodes.

The loop, top to bottom: open the dataset splits → build the model and AdamW with warm-up + cosine decay →
(resume) → for each epoch, shuffled minibatches of the train split through motion + FLA + planning losses, with
gradient clipping and steps with a non-finite loss or gradient skipped and counted → open-loop metrics on the
validation splits → an atomic checkpoint. The run directory ends with ``checkpoints/last`` (weights + training
state), ``logs/`` (CSV) and ``metrics.json``.

Checkpoints also land every ``checkpoint_every_steps`` optimizer steps and on SIGINT/SIGTERM (then the command
exits 130/143 with the resume command line). Each one records the batch position within the epoch and the torch
RNG state, so ``--resume`` continues mid-epoch with the same batches and dropout masks: on CPU with the same
threads the resumed run ends bit-identical to an uninterrupted one (docs/reliability.md).

    focalad-rl pretrain --config configs/pretrain.yaml --set data=data/highway --out runs/pretrain/focalad
"""

from __future__ import annotations

import itertools
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch
from tqdm import tqdm

from focalad_rl.checkpoint import load_checkpoint, load_training_state, save_checkpoint
from focalad_rl.config import ConfigError, param
from focalad_rl.data.dataset import minibatches, open_split
from focalad_rl.evaluation.open_loop import evaluate_open_loop
from focalad_rl.losses.config import LossConfig
from focalad_rl.losses.imitation import imitation_loss
from focalad_rl.model import FocalAD, ModelConfig
from focalad_rl.runtime import resolve_device, seed_everything
from focalad_rl.signals import GracefulStop, resume_command, stop_message


@dataclass
class OptimConfig:
    lr: float = param(1e-3, low=0.0, high=1.0, doc="AdamW peak learning rate")
    weight_decay: float = param(1e-4, low=0.0, high=1.0, doc="AdamW weight decay")
    batch_size: int = param(64, low=1, high=65536, doc="samples per step")
    epochs: int = param(20, low=1, high=10000, doc="passes over the train split")
    warmup_steps: int = param(100, low=0, doc="linear warm-up steps before the cosine decay")
    max_grad_norm: float = param(5.0, low=0.0, doc="gradient clipping norm (0 = off)")
    max_bad_steps: int = param(20, low=1, doc="abort after this many non-finite losses or gradients in a row")


@dataclass
class PretrainConfig:
    """``focalad-rl pretrain``: data, model, loss, optimiser."""

    data: str = param("data/highway", doc="dataset root written by `focalad-rl collect`")
    train_split: str = param("nominal-train", doc="split to train on")
    val_splits: list[str] = param(["nominal-val", "adversarial-val"], doc="splits scored after every epoch")
    model: ModelConfig = field(default_factory=ModelConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    seed: int = param(0, low=0, doc="seed of initialisation and batch order")
    device: str = param("auto", choices=("auto", "cpu", "cuda"), doc="auto = cuda when available")
    threads: int = param(2, low=1, high=256, doc="torch CPU threads")
    eval_batch_size: int = param(256, low=1, doc="batch size of the open-loop evaluation")
    checkpoint_every_steps: int = param(0, low=0, doc="also checkpoint every N optimizer steps mid-epoch "
                                                      "(0 = at epoch ends and on SIGINT/SIGTERM only)")
    max_train_samples: int = param(0, low=0, doc="use only the first N train samples (whole episodes first); 0 = all")
    verify_data: bool = param(True, doc="check shard checksums when opening the dataset")
    progress: bool = param(True, doc="show a progress bar")


CONFIG = PretrainConfig


def add_arguments(parser) -> None:
    parser.add_argument("--resume", action="store_true", help="continue from the run's checkpoints/last")
    parser.add_argument("--device", choices=("auto", "cpu", "cuda"), help="override config device")


def run(args, config: PretrainConfig, run_dir) -> int:
    if getattr(args, "device", None):
        config.device = args.device
    try:
        metrics = pretrain(config, run_dir, resume=getattr(args, "resume", False))
    except FloatingPointError as err:  # the run gave up on NaNs; the message names the intact checkpoint
        print(f"error: {err}", file=sys.stderr)
        return 1
    if metrics.get("stopped"):
        print(stop_message("pretrain", metrics["stopped"], run_dir.checkpoints / "last",
                           f"epoch {metrics['epoch'] + 1} batch {metrics['batch']} (step {metrics['steps']})",
                           resume_command("pretrain", run_dir.root)), file=sys.stderr)
        return metrics["exit_code"]
    print(f"pretrain: done in {metrics['wall_s']:.0f} s; checkpoint {run_dir.checkpoints / 'last'}")
    for split in config.val_splits:
        m = metrics["val"][split]
        print(f"  {split}: L2 avg {m['planning.stp3.l2_avg']:.3f} m, collision avg "
              f"{100 * m['planning.stp3.collision_avg']:.2f}%, minADE {m['motion.min_ade']:.3f} m")
    return 0


def pretrain(config: PretrainConfig, run_dir, resume: bool = False) -> dict:
    """Train and return the final metrics (also written to ``run_dir/metrics.json``)."""
    seed_everything(config.seed, config.threads)
    device = resolve_device(config.device)
    train = open_split(config.data, config.train_split, verify=config.verify_data)
    vals = {name: open_split(config.data, name, verify=config.verify_data) for name in config.val_splits}
    if len(train) == 0:
        raise ConfigError(f"{config.data}: split '{config.train_split}' is empty")
    if 0 < config.max_train_samples < len(train):
        train = train[torch.arange(config.max_train_samples)]  # a deterministic prefix, gathered into memory

    model = FocalAD(config.model).to(device)
    optimizer = torch.optim.AdamW(model.parameters(), lr=config.optim.lr, weight_decay=config.optim.weight_decay)
    steps_per_epoch = math.ceil(len(train) / config.optim.batch_size)
    schedule = torch.optim.lr_scheduler.LambdaLR(
        optimizer, _warmup_cosine(config.optim.warmup_steps, steps_per_epoch * config.optim.epochs))
    start_epoch, step, history, position = 0, 0, [], {}
    last = run_dir.checkpoints / "last"
    if resume:
        start_epoch, step, history, position = _resume(last, model, optimizer, schedule, device)

    logger = run_dir.logger("pretrain")
    generator = torch.Generator().manual_seed(config.seed)
    for _ in range(start_epoch):  # the batch order of a resumed run continues where it stopped
        torch.randperm(len(train), generator=generator)
    started, samples_seen = time.perf_counter(), 0
    bad_in_a_row = position.get("bad_in_a_row", 0)
    skipped = dict(position.get("skipped", {"loss": 0, "grad": 0}))  # steps dropped for non-finite loss/grad
    clip = config.optim.max_grad_norm or math.inf  # inf: measure the norm, never clip

    def save(epoch_done: int, batch_in_epoch: int) -> None:
        """An atomic checkpoint of all a bit-identical resume needs (batch position, RNG state, counters)."""
        where = {"epoch": epoch_done, "batch": batch_in_epoch, "step": step}
        meta = {"command": "pretrain", **where, "seed": config.seed, "data": config.data}
        state = {"optimizer": optimizer.state_dict(), "schedule": schedule.state_dict(), **where,
                 "rng": torch.get_rng_state(), "bad_in_a_row": bad_in_a_row, "skipped": dict(skipped),
                 "history": _plain(history)}
        save_checkpoint(last, model, meta=meta, training_state=state)

    with GracefulStop() as stop:
        for epoch in range(start_epoch, config.optim.epochs):
            model.train()
            skip = position.get("batch", 0) if epoch == start_epoch else 0
            batches = minibatches(train, config.optim.batch_size, generator=generator)
            bar = tqdm(itertools.islice(batches, skip, None), total=steps_per_epoch, initial=skip,
                       desc=f"epoch {epoch + 1}/{config.optim.epochs}", disable=not config.progress,
                       leave=False)
            for batch_in_epoch, batch in enumerate(bar, start=skip + 1):
                batch = batch.to(device)
                losses = imitation_loss(model(batch), batch, config.loss)
                losses = {k: v if k == "total" else v.detach() for k, v in losses.items()}
                fault = None
                if not torch.isfinite(losses["total"]):
                    fault = "loss"  # skip the step: a NaN must never reach the weights
                else:
                    optimizer.zero_grad(set_to_none=True)
                    losses["total"].backward()
                    if not torch.isfinite(torch.nn.utils.clip_grad_norm_(model.parameters(), clip)):
                        fault = "grad"  # a finite loss can still back-propagate inf * 0 = NaN
                        optimizer.zero_grad(set_to_none=True)
                if fault is not None:
                    bad_in_a_row += 1
                    skipped[fault] += 1
                    if bad_in_a_row >= config.optim.max_bad_steps:
                        raise FloatingPointError(
                            f"pretrain: {bad_in_a_row} non-finite losses/gradients in a row at step {step} "
                            f"(skipped so far: {skipped['loss']} losses, {skipped['grad']} gradients); "
                            f"last good checkpoint: {last if last.exists() else 'none yet'}")
                else:
                    bad_in_a_row = 0
                    optimizer.step()
                    schedule.step()
                    step += 1
                    samples_seen += int(batch.batch_size[0])
                    if step % 20 == 0:
                        for key in ("total", "motion", "fla", "plan", "plan_min_ade"):
                            logger.log_scalar(f"train/{key}", float(losses[key].detach()), step=step)
                        logger.log_scalar("train/skipped_steps", float(sum(skipped.values())), step=step)
                        bar.set_postfix(loss=f"{float(losses['total'].detach()):.3f}")
                    if config.checkpoint_every_steps and step % config.checkpoint_every_steps == 0:
                        save(epoch, batch_in_epoch)
                if stop.requested:
                    save(epoch, batch_in_epoch)
                    return {"stopped": stop.signal_name, "exit_code": stop.exit_code, "epoch": epoch,
                            "batch": batch_in_epoch, "steps": step, "skipped": dict(skipped)}

            val = {name: evaluate_open_loop(model, data, config.eval_batch_size, device)
                   for name, data in vals.items()}
            for name, metrics in val.items():
                for key in ("planning.stp3.l2_avg", "planning.stp3.collision_avg", "motion.min_ade",
                            "topk_recall"):
                    logger.log_scalar(f"{name}/{key}", metrics[key], step=step)
            history.append({"epoch": epoch + 1, "step": step, "skipped": dict(skipped), "val": val})
            save(epoch + 1, 0)
            if stop.requested:  # the signal came during validation: the epoch checkpoint is the stop point
                return {"stopped": stop.signal_name, "exit_code": stop.exit_code, "epoch": epoch + 1,
                        "batch": 0, "steps": step, "skipped": dict(skipped)}

    wall = time.perf_counter() - started
    final = history[-1]["val"] if history else {}
    metrics = {"command": "pretrain", "epochs": config.optim.epochs, "steps": step, "wall_s": wall,
               "train_samples": len(train), "samples_per_s": samples_seen / wall if wall > 0 else 0.0,
               "val": final, "history": history, "model": asdict(config.model), "seed": config.seed,
               "skipped_steps": sum(skipped.values()), "skipped": skipped}
    run_dir.write_metrics(metrics)
    return metrics


def _resume(last: Path, model, optimizer, schedule, device) -> tuple[int, int, list, dict]:
    """Load ``last`` (or ``last.prev`` when a kill hit between the two renames of a checkpoint swap)."""
    previous = last.with_name(last.name + ".prev")
    if not last.exists() and previous.exists():
        last = previous
    if not last.exists():
        raise ConfigError(f"--resume: no checkpoint at {last}")
    loaded, _, _ = load_checkpoint(last, map_location=device)
    model.load_state_dict(loaded.state_dict())
    state = load_training_state(last)
    optimizer.load_state_dict(state["optimizer"])
    schedule.load_state_dict(state["schedule"])
    if "rng" in state:  # dropout masks continue as if the run had never stopped
        torch.set_rng_state(state["rng"])
    batch = int(state.get("batch", 0))
    where = f"epoch {state['epoch'] + 1} batch {batch}" if batch else f"after epoch {state['epoch']}"
    print(f"pretrain: resuming {where} (step {state['step']}) from {last}")
    position = {"batch": batch, "bad_in_a_row": int(state.get("bad_in_a_row", 0)),
                "skipped": {k: int(v) for k, v in state.get("skipped", {"loss": 0, "grad": 0}).items()}}
    return int(state["epoch"]), int(state["step"]), list(state.get("history", [])), position


def _warmup_cosine(warmup: int, total: int):
    def factor(step: int) -> float:
        if step < warmup:
            return (step + 1) / warmup
        progress = min((step - warmup) / max(total - warmup, 1), 1.0)
        return 0.5 * (1 + math.cos(math.pi * progress)) * 0.95 + 0.05  # never all the way to zero
    return factor


def _plain(history: list) -> list:
    """History as nested dicts of floats (what ``torch.load(weights_only=True)`` accepts)."""
    return [{"epoch": h["epoch"], "step": h["step"], "skipped": dict(h.get("skipped", {})),
             "val": {s: {k: float(v) for k, v in m.items()} for s, m in h["val"].items()}} for h in history]
