"""Training curves of a fine-tuning run (``focalad-rl finetune``), read from its logs.

The run's torchrl CSV logger writes one file per scalar, ``logs/finetune/scalars/train/<name>.csv``, with
lines ``<frames>,<value>`` (no header; ``nan`` when no episode ended in that batch; a resumed run appends, so
a frame count can repeat and the last line wins). ``algos/finetune.py`` logs one line per collected batch of
every numeric field of its history record: ``episode_return``, ``collision_rate`` (and ``failure_rate`` where
the fine-tune logs it), ``kl_prior``, ``explained_variance``, ``warmup`` (1.0 while only the critic learns),
``adversarial_share`` (the curriculum), losses and speeds. When those files are missing (e.g. a
TensorBoard-logged run) the ``history`` list of the run's ``metrics.json`` holds the same per-batch values.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

#: the panels the report draws, in order: scalar name → axis label. The failure panel shows ``failure_rate``
#: when the run logged it and falls back to ``collision_rate`` (labelled so) for runs that predate it.
CURVES = {"episode_return": "episode return (ended episodes)",
          "failure_rate": "failure rate (ended episodes)",
          "collision_rate": "collision rate (ended episodes)",
          "eval_deterministic_failure_rate": "held-out failure rate, deterministic policy (what is shipped)",
          "eval_stochastic_failure_rate": "held-out failure rate, stochastic policy (what PPO collects with)",
          "kl_prior": "KL to the pretrained policy (nats)",
          "explained_variance": "explained variance of the critic (before each update)",
          "executed_acceleration": "mean executed acceleration refinement (m/s²)"}
#: read as context for the panels, not drawn as panels of their own
CONTEXT = ("warmup", "adversarial_share")
LOG_DIR = Path("logs") / "finetune" / "scalars" / "train"


def read_training_curves(run_dir: str | Path) -> dict[str, Any]:
    """``{"run": run_dir, "source": "csv" | "metrics.json", "curves": {name: [[frames, value], ...]}}`` for the
    names of :data:`CURVES` and :data:`CONTEXT` the run logged.

    Points are sorted by frames; nan values are dropped (JSON has no nan), so a curve can be empty. Raises
    FileNotFoundError naming the run directory when it holds neither the CSV logs nor a metrics.json history.
    """
    run_dir = Path(run_dir)
    csv_dir = run_dir / LOG_DIR
    names = (*CURVES, *CONTEXT)
    if (csv_dir / "episode_return.csv").is_file():
        curves = {name: _read_csv(csv_dir / f"{name}.csv") for name in names if (csv_dir / f"{name}.csv").is_file()}
        return {"run": str(run_dir), "source": "csv", "curves": curves}
    metrics = run_dir / "metrics.json"
    history = json.loads(metrics.read_text()).get("history") if metrics.is_file() else None
    if not history:
        raise FileNotFoundError(f"{run_dir}: no training logs ({csv_dir}/*.csv) and no metrics.json history; "
                                "is this a focalad-rl finetune run directory?")
    curves = {name: sorted([float(h["frames"]), float(h[name])] for h in history
                           if name in h and _finite(h[name])) for name in names if any(name in h for h in history)}
    return {"run": str(run_dir), "source": "metrics.json", "curves": curves}


def plotted_curves(training: dict[str, Any]) -> list[tuple[str, str]]:
    """``[(name, label), ...]``: the panels to draw, each with at least one finite point (failure_rate replaces
    collision_rate when both were logged)."""
    curves = training["curves"]
    skip = {"collision_rate"} if curves.get("failure_rate") else set()
    return [(name, label) for name, label in CURVES.items() if curves.get(name) and name not in skip]


def missing_curves(training: dict[str, Any]) -> list[str]:
    """Labels of the panels left out because their curve has no finite point (said in the report instead);
    the failure and collision panels stand in for each other."""
    plotted = {name for name, _ in plotted_curves(training)}
    rates = {"failure_rate", "collision_rate"}
    return [label for name, label in CURVES.items()
            if name not in plotted and not (name in rates and plotted & rates)]


def _read_csv(path: Path) -> list[list[float]]:
    points: dict[float, float] = {}
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        step, value = line.split(",")[:2]
        points[float(step)] = float(value)  # later lines (a resumed run) replace earlier ones
    return [[step, value] for step, value in sorted(points.items()) if _finite(value)]


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)
