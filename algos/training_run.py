"""What every training loop here shares: where to resume from, and counting the steps a NaN made it skip.

Both ``pretrain`` and ``finetune`` write their checkpoint to ``<run>/checkpoints/last`` by an atomic swap
(``focalad_rl.checkpoint.save_checkpoint``); a kill between its two renames leaves ``last.prev`` only, which
:func:`resume_checkpoint` falls back to. :class:`FaultCounter` is the non-finite guard: a step whose loss or
gradient is not finite is skipped (never reaches the weights) and counted, and ``max_in_a_row`` of them in a row
abort the run with a message naming the last good checkpoint. The graceful stop (SIGINT/SIGTERM → checkpoint →
exit 130/143 with the resume command) is :mod:`focalad_rl.signals`, used by both loops the same way.
"""

from __future__ import annotations

from pathlib import Path

import torch

from focalad_rl.config import ConfigError

FAULTS = ("loss", "grad")


def resume_checkpoint(last: Path) -> Path:
    """``last``, or ``last.prev`` when a kill hit between the renames of a checkpoint swap; ConfigError if none."""
    previous = last.with_name(last.name + ".prev")
    if not last.exists() and previous.exists():
        return previous
    if not last.exists():
        raise ConfigError(f"--resume: no checkpoint at {last}")
    return last


def finite_gradients(parameters, max_norm: float) -> tuple[bool, float]:
    """Clip ``parameters``' gradients to ``max_norm`` (0 or less: measure only); (finite?, pre-clip norm)."""
    params = [p for p in parameters if p.grad is not None]
    if not params:
        return True, 0.0
    norm = torch.nn.utils.clip_grad_norm_(params, max_norm if max_norm > 0 else float("inf"))
    return bool(torch.isfinite(norm)), float(norm)


class FaultCounter:
    """Counts skipped non-finite steps ("loss" or "grad"); ``max_in_a_row`` in a row raise FloatingPointError.

    Args:
        command: the loop's name, for the message ("pretrain", "finetune").
        max_in_a_row: consecutive faults that abort.
        last: the run's checkpoint path, named in the message when it exists.
    """

    def __init__(self, command: str, max_in_a_row: int, last: Path, skipped: dict | None = None,
                 in_a_row: int = 0):
        self.command, self.max_in_a_row, self.last = command, int(max_in_a_row), Path(last)
        self.skipped = {fault: int((skipped or {}).get(fault, 0)) for fault in FAULTS}
        self.in_a_row = int(in_a_row)

    @property
    def total(self) -> int:
        return sum(self.skipped.values())

    def ok(self) -> None:
        """A step went through: the run of faults is broken."""
        self.in_a_row = 0

    def fault(self, kind: str, where: str = "") -> None:
        """Count a skipped step of ``kind`` ("loss" or "grad"); raise after ``max_in_a_row`` in a row."""
        self.skipped[kind] += 1
        self.in_a_row += 1
        if self.in_a_row >= self.max_in_a_row:
            at = f" at {where}" if where else ""
            raise FloatingPointError(
                f"{self.command}: {self.in_a_row} non-finite losses/gradients in a row{at} (skipped so far: "
                f"{self.skipped['loss']} losses, {self.skipped['grad']} gradients); last good checkpoint: "
                f"{self.last if self.last.exists() else 'none yet'}")
