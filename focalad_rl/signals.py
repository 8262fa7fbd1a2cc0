"""Graceful stop: SIGINT/SIGTERM become a request that a training loop honours at its next step boundary.

A loop wraps itself in :class:`GracefulStop`, checks ``stop.requested`` after each optimizer step
(pretraining) or each collected batch (fine-tuning), and when set writes a checkpoint and returns. A second signal while the
first is pending raises ``KeyboardInterrupt`` at once, so an impatient Ctrl-C still works::

    with GracefulStop() as stop:
        for batch in batches:
            ...
            if stop.requested:
                save_checkpoint(...)
                break
    print(stop_message("pretrain", stop.signal_name, last, "step 120", resume_command("pretrain", run_dir)))
    return stop.exit_code

Handlers are only installed from the main thread (Python allows no other); elsewhere the object is inert.
"""

from __future__ import annotations

import shlex
import signal
import threading
from pathlib import Path

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class GracefulStop:
    """Context manager that records the first stop signal instead of dying from it."""

    def __init__(self, signals: tuple[int, ...] = STOP_SIGNALS) -> None:
        self.signals = signals
        self.signum: int | None = None
        self._previous: dict[int, object] = {}

    def __enter__(self) -> GracefulStop:  # noqa: PYI034  (typing.Self is 3.11+; the project supports 3.10)
        if threading.current_thread() is threading.main_thread():
            for sig in self.signals:
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        self._restore()

    def _restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def _handle(self, signum: int, frame) -> None:
        if self.signum is not None:  # the second signal: the user does not want to wait for a checkpoint
            self._restore()
            raise KeyboardInterrupt
        self.signum = signum

    def request(self, signum: int = signal.SIGTERM) -> None:
        """Ask for a stop without a signal (e.g. a time budget ran out)."""
        self.signum = signum

    @property
    def requested(self) -> bool:
        return self.signum is not None

    @property
    def signal_name(self) -> str:
        return signal.Signals(self.signum).name if self.signum is not None else ""

    @property
    def exit_code(self) -> int:
        """The shell convention for a death by signal (130 for SIGINT, 143 for SIGTERM)."""
        return 128 + self.signum if self.signum is not None else 0


def resume_command(command: str, run_root: str | Path, *extra: str) -> str:
    """The command line that continues a run: the run's own resolved config, its directory, ``--resume``."""
    root = Path(run_root)
    return shlex.join(["focalad-rl", command, "--config", str(root / "config.yaml"), "--out", str(root), *extra,
                       "--resume"])


def stop_message(command: str, signal_name: str, checkpoint: str | Path, where: str, resume: str) -> str:
    """One line for stderr: what stopped the run, where it stopped, what was saved and how to continue."""
    return (f"{command}: stopped by {signal_name} at {where}; checkpoint saved to {checkpoint}. "
            f"Resume with: {resume}")
