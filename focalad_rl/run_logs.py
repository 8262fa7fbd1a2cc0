"""A run's training log: torchrl's CSV logger under the run directory's ``logs/`` (TensorBoard instead when
``FOCALAD_LOGGER=tensorboard`` and it is installed).

Its own module because torchrl takes 0.6-1.1 s to import: the commands that write training logs (pretrain,
finetune) import it at module level, and runs.py, which every command imports, stays without it.
"""

from __future__ import annotations

import os

from torchrl.record.loggers import get_logger

from focalad_rl.runs import RunDir


def training_logger(run_dir: RunDir, exp_name: str = "run"):
    """A torchrl logger writing under ``run_dir.logs`` (CSV, or TensorBoard when ``FOCALAD_LOGGER=tensorboard``)."""
    backend = os.environ.get("FOCALAD_LOGGER", "csv")
    if backend == "tensorboard":
        try:
            import tensorboard  # noqa: F401  (optional: the [tensorboard] extra)
        except ImportError:
            backend = "csv"
    return get_logger(backend, logger_name=str(run_dir.logs), experiment_name=exp_name)
