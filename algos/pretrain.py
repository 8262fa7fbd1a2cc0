"""Imitation pretraining of FocalAD on logged expert episodes (``focalad-rl pretrain``: commands/pretrain.py).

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

Data-parallel (docs/scaling.md): ``torchrun --nproc-per-node N -m focalad_rl pretrain ...`` runs N processes
(gloo on CPU, NCCL with one GPU each) over the same global batches: every rank draws the same shuffle, takes
its ``batch_size / N`` slice of each batch, and DDP averages the gradients; the losses are normalised by entry
counts summed over the ranks (:func:`focalad_rl.losses.imitation.imitation_loss`), so a step equals the
one-process step on the same global batch up to float summation order. Only rank 0 validates and writes.
Dropout draws differ from a one-process run (each rank seeds its own masks), so compare with ``dropout=0``.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch
from torch.nn.parallel import DistributedDataParallel
from tqdm import tqdm

from focalad_rl import distributed
from focalad_rl.algos.training_run import FaultCounter, finite_gradients, resume_checkpoint
from focalad_rl.checkpoint import CONFIG as CHECKPOINT_CONFIG
from focalad_rl.checkpoint import (
    CheckpointError,
    load_checkpoint,
    load_training_state,
    read_checkpoint_info,
    save_checkpoint,
)
from focalad_rl.config import ConfigError, load_config_dict, param
from focalad_rl.data.dataset import ShardedSplit, open_split
from focalad_rl.evaluation.open_loop import evaluate_open_loop
from focalad_rl.losses.config import LossConfig
from focalad_rl.losses.imitation import imitation_loss
from focalad_rl.model import FocalAD, ModelConfig
from focalad_rl.process_setup import resolve_device, seed_everything
from focalad_rl.run_logs import training_logger
from focalad_rl.signals import GracefulStop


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
    val_splits: list[str] = param(default_factory=lambda: ["nominal-val", "adversarial-val"],  # noqa: RUF009
                                  doc="splits scored after every epoch")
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
    extra_train: list[str] = param(default_factory=list,  # noqa: RUF009
                                   doc="more training splits as ROOT:SPLIT (e.g. DAgger rounds), appended to "
                                       "train_split")
    init: str = param("", doc="checkpoint to start from (its model config must equal `model`); '' = fresh")
    verify_data: bool = param(True, doc="check shard checksums when opening the dataset")
    progress: bool = param(True, doc="show a progress bar")


LOGGED = ("total", "motion", "fla", "plan", "plan_min_ade")  # train/ scalars: means over the global batch


def pretrain(config: PretrainConfig, run_dir, resume: bool = False) -> dict:
    """Train and return the final metrics (also written to ``run_dir/metrics.json``)."""
    seed_everything(config.seed, config.threads)
    device = distributed.init(resolve_device(config.device))  # a no-op outside torchrun
    distributed.local_batch_size(config.optim.batch_size)  # the global batch must split evenly over the ranks
    main = distributed.is_main()
    verify = config.verify_data and distributed.is_local_main()  # one checksum pass per machine, not per rank
    train = open_split(config.data, config.train_split, verify=verify)
    vals = {name: open_split(config.data, name, verify=verify) for name in config.val_splits}
    if len(train) == 0:
        raise ConfigError(f"{config.data}: split '{config.train_split}' is empty")
    if 0 < config.max_train_samples < len(train):
        train = train[torch.arange(config.max_train_samples)]  # a deterministic prefix, gathered into memory

    if config.extra_train:
        train = ShardedSplit(list(train.shards) + [shard for spec in config.extra_train
                                                   for shard in _open_extra(spec, verify).shards], train.name)
    model = FocalAD(config.model).to(device)
    if config.init and not resume:
        _check_same_model(Path(config.init), config.model, what="init")
        model.load_state_dict(load_checkpoint(config.init)[0].state_dict())
    if distributed.world_size() > 1:  # each rank its own dropout masks (the initialisation above is shared)
        torch.manual_seed(config.seed + 1_000_003 * distributed.rank())
    optimizer = torch.optim.AdamW(model.parameters(), lr=config.optim.lr, weight_decay=config.optim.weight_decay)
    steps_per_epoch = math.ceil(len(train) / config.optim.batch_size)
    schedule = torch.optim.lr_scheduler.LambdaLR(
        optimizer, _warmup_cosine(config.optim.warmup_steps, steps_per_epoch * config.optim.epochs))
    start_epoch, step, history, position = 0, 0, [], {}
    last = run_dir.checkpoints / "last"
    if resume:
        start_epoch, step, history, position = _resume(last, model, optimizer, schedule, device)
    net, loss_kwargs = model, {}
    if distributed.world_size() > 1:  # gradients averaged over ranks; losses normalised by global counts
        net = DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)
        loss_kwargs = {"count_mean": distributed.mean_over_ranks}

    logger = training_logger(run_dir, "pretrain") if main else None
    generator = torch.Generator().manual_seed(config.seed)  # the same seed on every rank: one global order
    for _ in range(start_epoch):  # the batch order of a resumed run continues where it stopped
        torch.randperm(len(train), generator=generator)
    started, samples_seen, last_loss = time.perf_counter(), 0, None
    # steps dropped for a non-finite loss/grad, and how many in a row (algos/training_run.py)
    faults = FaultCounter("pretrain", config.optim.max_bad_steps, last, position.get("skipped"),
                          position.get("bad_in_a_row", 0))
    skipped = faults.skipped
    clip = config.optim.max_grad_norm  # 0: measure the norm, never clip (finite_gradients)

    def save(epoch_done: int, batch_in_epoch: int) -> None:
        """An atomic checkpoint of all a bit-identical resume needs (batch position, RNG state, counters)."""
        rng = distributed.gather(torch.get_rng_state())  # every rank's dropout stream (a collective)
        if not main:
            return
        where = {"epoch": epoch_done, "batch": batch_in_epoch, "step": step}
        meta = {"command": "pretrain", **where, "seed": config.seed, "data": config.data}
        state = {"optimizer": optimizer.state_dict(), "schedule": schedule.state_dict(), **where,
                 "rng": rng[0], "bad_in_a_row": faults.in_a_row, "skipped": dict(skipped),
                 "history": _plain(history), **({"rng_ranks": rng} if len(rng) > 1 else {})}
        save_checkpoint(last, model, meta=meta, training_state=state)

    def validate() -> dict:
        return {name: evaluate_open_loop(model, data, config.eval_batch_size, device)
                for name, data in vals.items()}

    with GracefulStop() as stop:
        for epoch in range(start_epoch, config.optim.epochs):
            net.train()
            skip = position.get("batch", 0) if epoch == start_epoch else 0
            bar = tqdm(_rank_batches(train, config.optim.batch_size, generator, skip), total=steps_per_epoch,
                       initial=skip, desc=f"epoch {epoch + 1}/{config.optim.epochs}",
                       disable=not (config.progress and main), leave=False)
            for batch_in_epoch, batch, global_size in bar:
                batch = batch.to(device)
                losses = imitation_loss(net(batch), batch, config.loss, **loss_kwargs)
                losses = {k: v if k == "total" else v.detach() for k, v in losses.items()}
                # one collective a step: the global batch's loss values, and whether any rank was signalled
                flag = losses["total"].new_tensor(float(stop.requested))
                reduced = dict(zip((*LOGGED, "stop"), distributed.mean_over_ranks(
                    torch.stack([*(losses[k].detach() for k in LOGGED), flag])).tolist()))
                stopping = reduced["stop"] > 0  # from the reduced flag: every rank stops at this batch
                if stopping and not stop.requested:
                    stop.request()  # another rank was signalled
                fault = None
                if not math.isfinite(reduced["total"]):
                    fault = "loss"  # skip the step (on every rank): a NaN must never reach the weights
                else:
                    optimizer.zero_grad(set_to_none=True)
                    losses["total"].backward()
                    if not finite_gradients(model.parameters(), clip)[0]:
                        fault = "grad"  # a finite loss can still back-propagate inf * 0 = NaN
                        optimizer.zero_grad(set_to_none=True)
                if fault is not None:
                    faults.fault(fault, where=f"step {step}")
                else:
                    faults.ok()
                    optimizer.step()
                    schedule.step()
                    step += 1
                    samples_seen += global_size
                    last_loss = reduced["total"]
                    if step % 20 == 0 and logger is not None:
                        for key in LOGGED:
                            logger.log_scalar(f"train/{key}", reduced[key], step=step)
                        logger.log_scalar("train/skipped_steps", float(sum(skipped.values())), step=step)
                        bar.set_postfix(loss=f"{reduced['total']:.3f}")
                    if config.checkpoint_every_steps and step % config.checkpoint_every_steps == 0:
                        save(epoch, batch_in_epoch)
                if stopping:
                    save(epoch, batch_in_epoch)
                    return {"stopped": stop.signal_name, "exit_code": stop.exit_code, "epoch": epoch,
                            "batch": batch_in_epoch, "steps": step, "skipped": dict(skipped)}

            val = distributed.from_main(validate)  # rank 0 scores, the others wait for its numbers
            for name, metrics in val.items() if logger is not None else ():
                for key in ("planning.stp3.l2_avg", "planning.stp3.collision_avg", "motion.min_ade",
                            "topk_recall"):
                    logger.log_scalar(f"{name}/{key}", metrics[key], step=step)
            history.append({"epoch": epoch + 1, "step": step, "skipped": dict(skipped), "val": val})
            save(epoch + 1, 0)
            if distributed.any_rank(stop.requested, device):  # signalled during validation: the epoch
                if not stop.requested:                           # checkpoint is the stop point
                    stop.request()
                return {"stopped": stop.signal_name, "exit_code": stop.exit_code, "epoch": epoch + 1,
                        "batch": 0, "steps": step, "skipped": dict(skipped)}

    if resume and samples_seen == 0 and run_dir.metrics_path.is_file():
        # the resume landed on a finished checkpoint: its metrics.json has the real loss and speed, keep it
        return {**json.loads(run_dir.metrics_path.read_text()), "already_finished": True}
    wall = time.perf_counter() - started
    final = history[-1]["val"] if history else {}
    measured = samples_seen > 0  # else nothing ran here: no speed to report (None, not a fake 0)
    metrics = {"command": "pretrain", "epochs": config.optim.epochs, "steps": step,
               "wall_s": wall if measured else None, "train_samples": len(train),
               "samples_per_s": samples_seen / wall if measured and wall > 0 else None,
               "val": final, "history": history, "model": asdict(config.model), "seed": config.seed,
               "skipped_steps": sum(skipped.values()), "skipped": skipped, "train_loss": last_loss,
               "processes": distributed.world_size()}
    if main:
        run_dir.write_metrics(metrics)
    return metrics


def _open_extra(spec: str, verify: bool):
    """``ROOT:SPLIT`` → the split (one line naming the entry when it is malformed or missing)."""
    root, sep, split = spec.rpartition(":")
    if not sep or not root or not split:
        raise ConfigError(f"pretrain: extra_train entry {spec!r} is not ROOT:SPLIT")
    return open_split(root, split, verify=verify)


def _rank_batches(train, batch_size: int, generator: torch.Generator, skip: int):
    """(batch number from 1, this rank's share of the batch, the global batch's size) for one epoch.

    The global order is one ``randperm`` an epoch from ``generator`` (as :func:`minibatches`), the same on
    every rank; each rank gathers only its contiguous slice of each global batch. Batches up to ``skip`` are
    passed over without reading them (a resumed epoch); a last batch with fewer samples than ranks is
    dropped.
    """
    order = torch.randperm(len(train), generator=generator)
    for number, start in enumerate(range(0, len(train), batch_size), start=1):
        index = order[start:start + batch_size]
        if number > skip and len(index) >= distributed.world_size():
            yield number, train[distributed.shard(index)], len(index)


def _resume(last: Path, model, optimizer, schedule, device) -> tuple[int, int, list, dict]:
    """Load ``last`` (or ``last.prev`` when a kill hit between the two renames of a checkpoint swap)."""
    last = resume_checkpoint(last)
    _check_same_model(last, model.config)
    loaded, _, _ = load_checkpoint(last, map_location=device)
    model.load_state_dict(loaded.state_dict())
    state = load_training_state(last)
    optimizer.load_state_dict(state["optimizer"])
    schedule.load_state_dict(state["schedule"])
    streams = state.get("rng_ranks", [state["rng"]] if "rng" in state else [])
    if len(streams) == distributed.world_size():  # dropout masks continue as if the run had never stopped
        torch.set_rng_state(streams[distributed.rank()])
    batch = int(state.get("batch", 0))
    where = f"epoch {state['epoch'] + 1} batch {batch}" if batch else f"after epoch {state['epoch']}"
    if distributed.is_main():
        print(f"pretrain: resuming {where} (step {state['step']}) from {last}")
        if streams and len(streams) != distributed.world_size():
            print(f"pretrain: saved by {len(streams)} process(es), resumed by {distributed.world_size()}: "
                  "same batches, fresh dropout masks")
    position = {"batch": batch, "bad_in_a_row": int(state.get("bad_in_a_row", 0)),
                "skipped": {k: int(v) for k, v in state.get("skipped", {"loss": 0, "grad": 0}).items()}}
    return int(state["epoch"]), int(state["step"]), list(state.get("history", [])), position


def _check_same_model(checkpoint: Path, config: ModelConfig, what: str = "--resume") -> None:
    """A resume must rebuild the checkpoint's architecture: one line naming the differing ``model.*`` keys
    (instead of torch's size-mismatch traceback)."""
    try:
        saved = asdict(load_config_dict(ModelConfig, read_checkpoint_info(checkpoint)["model"]))
    except ConfigError as err:
        raise CheckpointError(f"{checkpoint / CHECKPOINT_CONFIG}: {err}") from None
    wanted = asdict(config)
    differ = [k for k in wanted if saved.get(k) != wanted[k]]
    if differ:
        pairs = ", ".join(f"model.{k}={saved.get(k)!r} (this run: {wanted[k]!r})" for k in differ)
        hint = ("resume with the run's own config (--config <run>/config.yaml) or start a new --out"
                if what == "--resume" else "set the same model.* keys as the checkpoint")
        raise ConfigError(f"{what}: {checkpoint} was trained with {pairs}; {hint}")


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
