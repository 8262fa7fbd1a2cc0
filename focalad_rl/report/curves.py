"""Training curves of a fine-tuning run (``focalad-rl finetune``), read from its logs.

The run's torchrl CSV logger writes one file per scalar, ``logs/finetune/scalars/train/<name>.csv``, with
lines ``<frames>,<value>`` (no header; ``nan`` when no episode ended in that batch; a resumed run appends, so
a frame count can repeat and the last line wins). When those files are missing (e.g. a TensorBoard-logged run)
the ``history`` list of the run's ``metrics.json`` holds the same per-iteration values.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

#: the curves the report draws: scalar name → axis label
CURVES = {"episode_return": "episode return", "collision_rate": "collision rate (ended episodes)",
          "kl_prior": "KL to the prior (nats)"}
LOG_DIR = Path("logs") / "finetune" / "scalars" / "train"


def read_training_curves(run_dir: str | Path) -> dict[str, Any]:
    """``{"run": run_dir, "source": "csv" | "metrics.json", "curves": {name: [[frames, value], ...]}}``.

    Points are sorted by frames; nan values are dropped (JSON has no nan). Raises FileNotFoundError naming the
    run directory when it holds neither the CSV logs nor a metrics.json with a history.
    """
    run_dir = Path(run_dir)
    csv_dir = run_dir / LOG_DIR
    if all((csv_dir / f"{name}.csv").is_file() for name in CURVES):
        curves = {name: _read_csv(csv_dir / f"{name}.csv") for name in CURVES}
        return {"run": str(run_dir), "source": "csv", "curves": curves}
    metrics = run_dir / "metrics.json"
    history = json.loads(metrics.read_text()).get("history") if metrics.is_file() else None
    if not history:
        raise FileNotFoundError(f"{run_dir}: no training logs ({csv_dir}/*.csv) and no metrics.json history; "
                                "is this a focalad-rl finetune run directory?")
    curves = {name: sorted([float(h["frames"]), float(h[name])] for h in history
                           if name in h and _finite(h[name])) for name in CURVES}
    return {"run": str(run_dir), "source": "metrics.json", "curves": curves}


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
