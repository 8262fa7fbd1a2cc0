"""Checkpoints that load without executing code: safetensors weights + JSON config, written atomically.

A model directory (``pretrained/focalad-highway/``, ``runs/pretrain/x/checkpoints/last/``) holds::

    model.safetensors   the FocalAD weights (and any extra named modules, prefixed ``<name>.``)
    config.json         {"format": 1, "kind": "focalad", "model": <ModelConfig as dict>, "meta": {...}}
    training_state.pt   (run checkpoints only) optimizer/scheduler/counters, read with weights_only=True

Directories are written to a temp name, fsynced and renamed, and the previous one is kept as ``<name>.prev``
until the new one is complete, so a crash never leaves only a half checkpoint. Loading checks the format, the
architecture (every key and shape) and refuses anything else with one line naming the file.
"""

from __future__ import annotations

import json
import os
import pickle
import re
import shutil
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from focalad_rl.config import ConfigError, InputError, load_config_dict
from focalad_rl.model import FocalAD, ModelConfig
from focalad_rl.model.head_spec import HeadSpec
from focalad_rl.model.refinement import PlanRefinement

FORMAT_VERSION = 1
WEIGHTS = "model.safetensors"
CONFIG = "config.json"
TRAINING_STATE = "training_state.pt"


class CheckpointError(InputError):
    """A checkpoint that cannot be loaded; the message names the file and the problem."""


def save_checkpoint(directory: str | Path, model: FocalAD, meta: dict[str, Any] | None = None,
                    extra_modules: dict[str, torch.nn.Module] | None = None,
                    training_state: dict[str, Any] | None = None) -> Path:
    """Write ``model`` (+ named extra modules such as a value head, + the training state needed to resume)
    to ``directory`` atomically."""
    directory = Path(directory)
    tmp = directory.with_name(f".{directory.name}.tmp{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    tensors = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    for name, module in (extra_modules or {}).items():
        tensors.update({f"{name}.{k}": v.detach().cpu().contiguous() for k, v in module.state_dict().items()})
    save_file(tensors, str(tmp / WEIGHTS))
    info = {"format": FORMAT_VERSION, "kind": "focalad", "model": asdict(model.config), "meta": meta or {},
            "extra_modules": sorted(extra_modules or {})}
    (tmp / CONFIG).write_text(json.dumps(info, indent=2, sort_keys=True, default=str) + "\n")
    if training_state is not None:
        torch.save(training_state, tmp / TRAINING_STATE)
    for path in tmp.iterdir():
        with open(path, "rb") as fh:
            os.fsync(fh.fileno())
    previous = directory.with_name(directory.name + ".prev")
    if directory.exists():
        shutil.rmtree(previous, ignore_errors=True)
        os.replace(directory, previous)
    os.replace(tmp, directory)
    shutil.rmtree(previous, ignore_errors=True)
    return directory


def read_checkpoint_info(directory: str | Path) -> dict[str, Any]:
    """The parsed ``config.json`` of a checkpoint, checked for format and kind."""
    path = Path(directory) / CONFIG
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint config not found")
    try:
        info = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise CheckpointError(f"{path}: not valid JSON ({err.msg} at line {err.lineno})") from None
    if not isinstance(info, dict):
        raise CheckpointError(f"{path}: not a checkpoint config (a JSON object), got {type(info).__name__}")
    if info.get("kind") != "focalad":
        raise CheckpointError(f"{path}: kind {info.get('kind')!r} is not 'focalad', so this is not a FocalAD "
                              "checkpoint")
    if info.get("format") != FORMAT_VERSION:
        raise CheckpointError(f"{path}: checkpoint format {info.get('format')!r} is not supported (this version "
                              f"reads format {FORMAT_VERSION})")
    return info


def load_checkpoint(directory: str | Path, map_location: str | torch.device = "cpu"
                    ) -> tuple[FocalAD, dict[str, Any], dict[str, torch.Tensor]]:
    """Load a FocalAD checkpoint: (model in eval mode, info dict, extra tensors keyed ``<module>.<param>``)."""
    directory = Path(directory)
    info = read_checkpoint_info(directory)
    try:
        config = load_config_dict(ModelConfig, info["model"], source=str(directory / CONFIG) + " model")
    except ConfigError as err:
        raise CheckpointError(str(err)) from None
    weights_path = directory / WEIGHTS
    if not weights_path.is_file():
        raise CheckpointError(f"{weights_path}: weights not found")
    try:
        tensors = load_file(str(weights_path), device=str(map_location))
    except (SafetensorError, OSError, ValueError) as err:
        raise CheckpointError(f"{weights_path}: unreadable safetensors file ({err})") from None
    model = FocalAD(config)
    extras = set(info.get("extra_modules", []))
    own = {k: v for k, v in tensors.items() if k.split(".", 1)[0] not in extras}
    extra = {k: v for k, v in tensors.items() if k.split(".", 1)[0] in extras}
    expected = model.state_dict()
    missing = sorted(set(expected) - set(own))
    unexpected = sorted(set(own) - set(expected))
    if missing or unexpected:
        what = f"missing '{missing[0]}'" if missing else f"unexpected '{unexpected[0]}'"
        raise CheckpointError(f"{weights_path}: weights do not match the architecture in {CONFIG} ({what})")
    for key, value in own.items():
        if value.shape != expected[key].shape:
            raise CheckpointError(f"{weights_path}: '{key}' has shape {list(value.shape)}, the architecture "
                                  f"expects {list(expected[key].shape)}")
    for key, value in tensors.items():  # training never writes a NaN, so one here means a broken file
        if value.is_floating_point() and not bool(torch.isfinite(value).all()):
            raise CheckpointError(f"{weights_path}: weight '{key}' has NaN/inf values; a broken checkpoint is "
                                  "refused, not scored")
    model.load_state_dict(own)
    model.to(map_location).eval()
    return model, info, extra


def check_finite_outputs(out, keys: tuple[str, ...], source: str) -> None:
    """Raise :class:`CheckpointError` naming ``source`` when any of ``out[key]`` holds NaN/inf.

    Args:
        out: the model's output mapping (a TensorDict or dict of tensors, any batch shape).
        keys: output names to check, e.g. ("plan_traj", "plan_logits").
        source: what produced them, usually the checkpoint directory (and the split or episode).
    """
    for key in keys:
        value = out[key]
        finite = torch.isfinite(value)
        if not bool(finite.all()):
            first = [int(i) for i in (~finite).nonzero()[0]]
            raise CheckpointError(f"{source}: model output '{key}' is not finite (NaN/inf at index {first}); the "
                                  "checkpoint is broken and is not scored")


def load_training_state(directory: str | Path) -> dict[str, Any]:
    """The optimizer/scheduler/counter state saved beside a run checkpoint (tensors and plain data only)."""
    path = Path(directory) / TRAINING_STATE
    if not path.is_file():
        raise CheckpointError(f"{path}: no training state to resume from")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)  # refuses pickled code
    except pickle.UnpicklingError:  # weights_only met a Python object (or opcode) beyond tensors and plain data
        raise CheckpointError(f"{path}: refused: not plain tensor data (loading it would unpickle Python objects, "
                              "which can run code), so it was not loaded") from None
    except Exception as err:  # noqa: BLE001  (torch raises many types for a damaged file; all get one line)
        raise CheckpointError(f"{path}: unreadable training state, damaged or truncated ({type(err).__name__}: "
                              f"{_first_sentence(str(err))})") from None


def _first_sentence(text: str, limit: int = 120) -> str:
    """The first sentence of a library message, without ANSI escapes or line breaks, at most ``limit`` chars."""
    plain = re.sub(r"\x1b\[[0-9;]*[A-Za-z]", "", text).replace("\n", " ").replace("\t", " ")
    return plain.split(". ", 1)[0].strip()[:limit]


def load_refinement(model: FocalAD, info: dict[str, Any], extra: dict[str, torch.Tensor]
                    ) -> PlanRefinement | None:
    """The fine-tuned refinement head a checkpoint carries (``extra_modules`` "refinement"), rebuilt from the
    :class:`~focalad_rl.model.head_spec.HeadSpec` in its meta, or None for a checkpoint without a head."""
    if "refinement" not in info.get("extra_modules", []):
        return None
    meta = info.get("meta", {})
    source = f"checkpoint of {meta.get('command', 'an unknown command')}"
    try:
        spec = HeadSpec.from_meta(meta, source=source)
    except ConfigError as err:
        raise CheckpointError(str(err)) from None
    try:
        head = PlanRefinement(model.feature_dim, model.config.plan_modes, spec, model.config.top_k)
        head.load_state_dict({k.split(".", 1)[1]: v for k, v in extra.items() if k.startswith("refinement.")})
    except (KeyError, ValueError, RuntimeError) as err:
        raise CheckpointError(f"{source}: refinement head does not match its spec {spec.architecture()}: "
                              f"{_first_sentence(str(err))}") from None
    return head.to(next(model.parameters()).device).eval()
