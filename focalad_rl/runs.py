"""Run directories: every command writes under one folder with its resolved config, logs and metrics.

Layout of ``runs/<command>/<name>/`` (or ``--out``)::

    config.yaml      the resolved config the run used
    logs/            torchrl CSV (and TensorBoard, when installed) scalars (run_logs.py)
    checkpoints/     model and optimizer states
    metrics.json     the run's final numbers
"""

from __future__ import annotations

import gzip
import json
import math
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from focalad_rl.config import ConfigError, save_config


@dataclass
class RunDir:
    """Where one command's outputs go."""

    root: Path

    @property
    def logs(self) -> Path:
        return self.root / "logs"

    @property
    def checkpoints(self) -> Path:
        return self.root / "checkpoints"

    @property
    def metrics_path(self) -> Path:
        return self.root / "metrics.json"

    def save_config(self, config: Any) -> Path:
        return save_config(config, self.root / "config.yaml")

    def write_metrics(self, metrics: dict[str, Any]) -> Path:
        """metrics.json as strict JSON: NaN/inf become ``null`` (``json.dump`` would write bare ``NaN``)."""
        return write_json_atomic(self.metrics_path, metrics, strict=True)


def existing_run(root: str | Path) -> list[str]:
    """What a run directory already holds that a fresh run would overwrite: ``metrics.json`` and
    ``checkpoints/last*`` (relative paths, sorted); empty for a new or empty directory."""
    root = Path(root)
    found = ["metrics.json"] if (root / "metrics.json").is_file() else []
    checkpoints = root / "checkpoints"
    if checkpoints.is_dir():
        found += [f"checkpoints/{p.name}" for p in sorted(checkpoints.iterdir()) if p.name.startswith("last")]
    return found


def refuse_overwrite(command: str, root: str | Path, resume: bool, overwrite: bool, clear: bool = True) -> None:
    """Before a resumable command writes into ``root``: a fresh run (no ``--resume``) never silently replaces
    an earlier one. Raises ``ConfigError`` (one line) unless ``overwrite``; then, when ``clear``, removes the old
    checkpoints, logs and metrics first (so a stale metrics.json can never pass for the new run's)."""
    found = existing_run(root)
    if resume or not found:
        return
    if not overwrite:
        raise ConfigError(f"focalad-rl {command}: {root} already holds a run ({', '.join(found)}); continue it "
                          "with --resume, or pass --overwrite to replace it")
    if not clear:
        return
    Path(root, "metrics.json").unlink(missing_ok=True)
    for sub in ("checkpoints", "logs"):
        shutil.rmtree(Path(root, sub), ignore_errors=True)


def make_run_dir(command: str, name: str | None = None, out: str | Path | None = None) -> RunDir:
    """Create ``out`` or ``runs/<command>/<name or timestamp>`` and return it."""
    root = Path(out) if out is not None else Path("runs") / command / (name or time.strftime("%Y%m%d-%H%M%S"))
    root.mkdir(parents=True, exist_ok=True)
    (root / "logs").mkdir(exist_ok=True)
    (root / "checkpoints").mkdir(exist_ok=True)
    return RunDir(root)


def write_json_atomic(path: str | Path, data: Any, strict: bool = False) -> Path:
    """Write JSON through a temp file, fsync, rename: a crash never leaves half a file.

    ``strict``: non-finite floats (also numpy scalars and arrays) are written as ``null`` and nothing else
    non-standard can slip through (``allow_nan=False``), so any JSON reader, browsers included, parses it.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    if strict:
        data = strict_json(data)
    with open(tmp, "w") as fh:
        json.dump(data, fh, indent=2, sort_keys=True, default=_json_default, allow_nan=not strict)
        fh.write("\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path


def read_json(path: str | Path) -> Any:
    """A metrics file as written (``.json``) or as committed compressed (``.json.gz``, ``gzip -c metrics.json``)."""
    path = Path(path)
    data = path.read_bytes()
    return json.loads(gzip.decompress(data) if path.suffix == ".gz" else data)


def strict_json(value: Any) -> Any:
    """``value`` with every NaN/inf float (Python, numpy scalar or array element) replaced by ``None``."""
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return strict_json(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
