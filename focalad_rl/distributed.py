"""Data-parallel plumbing for ``torchrun``: process group, ranks, collectives, each rank's share of a batch.

``torchrun --nproc-per-node N -m focalad_rl pretrain ...`` starts N copies of the command with ``RANK``,
``WORLD_SIZE``, ``LOCAL_RANK``, ``MASTER_ADDR`` and ``MASTER_PORT`` in the environment. :func:`init` joins
them into one process group (gloo for CPU tensors, NCCL when the device is CUDA, one GPU per local rank);
outside torchrun (``WORLD_SIZE`` unset or 1) every function here is a no-op or the identity, so
single-process code runs unchanged and pays no collective. Only rank 0 writes files (:func:`is_main`)::

    device = distributed.init(resolve_device("auto"))   # cuda:LOCAL_RANK, or cpu
    index = distributed.shard(global_index)              # this rank's contiguous slice of the global batch
    loss = distributed.mean_over_ranks(loss.detach())    # the same value on every rank
    if distributed.is_main():
        save(...)
    distributed.teardown()
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from datetime import timedelta
from typing import TypeVar

import torch
import torch.distributed as dist

from focalad_rl.config import ConfigError

T = TypeVar("T")


def launched() -> bool:
    """True when started by torchrun (or any launcher) with ``WORLD_SIZE`` > 1 in the environment."""
    return _env_int("WORLD_SIZE", 1) > 1


def env_world_size() -> int:
    """``WORLD_SIZE`` from the environment (1 when unset): known before :func:`init`."""
    return _env_int("WORLD_SIZE", 1)


def initialized() -> bool:
    return dist.is_available() and dist.is_initialized()


def world_size() -> int:
    """Processes in the group (1 outside torchrun)."""
    return dist.get_world_size() if initialized() else 1


def rank() -> int:
    """This process's rank, 0 … world_size - 1 (0 outside torchrun)."""
    return dist.get_rank() if initialized() else 0


def is_main() -> bool:
    """Rank 0: the one process that writes checkpoints, logs, metrics and progress bars."""
    return rank() == 0


def is_local_main() -> bool:
    """Local rank 0: the one process per machine that checks files every rank of that machine reads."""
    return _env_int("LOCAL_RANK", 0) == 0 if initialized() else True


def init(device: torch.device) -> torch.device:
    """Join the torchrun process group once (idempotent) and return this rank's device.

    Backend: NCCL when ``device`` is CUDA (each process takes GPU ``LOCAL_RANK`` and gets
    ``cuda:LOCAL_RANK``), gloo otherwise. Without torchrun it returns ``device`` unchanged and starts nothing.
    """
    if not launched():
        return device
    if device.type == "cuda":
        local = _env_int("LOCAL_RANK", 0)
        if local >= torch.cuda.device_count():
            raise ConfigError(f"LOCAL_RANK {local}: only {torch.cuda.device_count()} CUDA device(s) visible; "
                              "start at most that many processes per node")
        torch.cuda.set_device(local)
        device = torch.device("cuda", local)
    if not initialized():
        if not dist.is_available():
            raise ConfigError(f"WORLD_SIZE={env_world_size()} but this torch build has no torch.distributed")
        # 30 minutes: the other ranks wait in a collective while rank 0 alone validates or writes
        dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo",
                                timeout=timedelta(minutes=30))
    return device


def teardown() -> None:
    """Leave the process group (no-op when none was joined)."""
    if initialized():
        dist.destroy_process_group()


@contextmanager
def process_group(device: torch.device | None) -> Iterator[None]:
    """:func:`init` for the duration of a command, then :func:`teardown` (also on errors)."""
    if launched():
        init(device if device is not None else torch.device("cpu"))
    try:
        yield
    finally:
        teardown()


def mean_over_ranks(values: torch.Tensor) -> torch.Tensor:
    """The element-wise mean of ``values`` over all ranks (a new tensor; ``values`` itself when alone).

    A collective: every rank must call it, in the same order, with the same shape.
    """
    if world_size() == 1:
        return values
    total = values.detach().clone()
    dist.all_reduce(total, op=dist.ReduceOp.SUM)
    return total / world_size()


def any_rank(flag: bool, device: torch.device) -> bool:
    """Whether ``flag`` is true on at least one rank (a collective); ``flag`` itself when alone."""
    if world_size() == 1:
        return flag
    return bool(mean_over_ranks(torch.tensor([float(flag)], device=device)) > 0)


def from_main(make: Callable[[], T]) -> T:
    """``make()`` on rank 0, its (picklable) result sent to every rank; ``make()`` itself when alone."""
    if world_size() == 1:
        return make()
    box = [make() if is_main() else None]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def gather(value: T) -> list[T]:
    """Every rank's (picklable) ``value``, in rank order, on every rank; ``[value]`` when alone."""
    if world_size() == 1:
        return [value]
    out: list = [None] * world_size()
    dist.all_gather_object(out, value)
    return out


def local_batch_size(global_batch_size: int) -> int:
    """Samples per rank of a global batch; the global size must divide evenly over the ranks."""
    world = world_size()
    if global_batch_size % world:
        raise ConfigError(f"optim.batch_size={global_batch_size} does not divide over {world} processes; "
                          f"use a multiple of {world}")
    return global_batch_size // world


def shard(index: torch.Tensor) -> torch.Tensor:
    """This rank's contiguous slice of a global batch's sample indices [B] (sizes differ by at most one when
    B does not divide: only a split's last, smaller batch)."""
    return index.tensor_split(world_size())[rank()] if world_size() > 1 else index


def _env_int(name: str, default: int) -> int:
    value = os.environ.get(name, "")
    try:
        return int(value) if value else default
    except ValueError:
        raise ConfigError(f"environment variable {name}={value!r} is not an integer") from None
