"""Run one parsed ``focalad-rl`` subcommand: its config, its device, the torchrun process group, its run directory.

:mod:`focalad_rl.cli` parses the command line and loads this module by name (:data:`focalad_rl.cli.LAUNCHER`) once
a subcommand is to run, so ``focalad-rl --help`` reads no torch; everything here is imported at module level.

A subcommand whose config has a ``device`` field gets ``--device`` (added by the CLI's parser), applied to the config
before anything runs, so the saved config.yaml says what ran, and ``cuda`` without a GPU fails here, before any data
or model is touched. Under ``torchrun`` (``WORLD_SIZE`` > 1) only modules with ``DATA_PARALLEL = True`` run; rank 0
makes the run directory and the other ranks write into the same one (focalad_rl/distributed.py). Bad input of any
kind (:class:`focalad_rl.config.InputError`) is one line on stderr and exit status 2.
"""

from __future__ import annotations

import sys

import torch

from focalad_rl import distributed
from focalad_rl.config import ConfigError, InputError, load_config
from focalad_rl.process_setup import resolve_device
from focalad_rl.runs import make_run_dir, refuse_overwrite


def run(name: str, module, args) -> int:
    """Run subcommand ``name`` (its loaded ``module``) on its parsed ``args``; the process's exit status."""
    try:
        schema = getattr(module, "CONFIG", None)
        config = load_config(schema, args.config, args.overrides) if schema is not None else None
        if schema is None and (args.config or args.overrides):
            raise ConfigError(f"focalad-rl {name} takes no config, got --config/--set")
        device = _device(args, config)
        if distributed.launched() and not getattr(module, "DATA_PARALLEL", False):
            raise ConfigError(f"focalad-rl {name}: runs as one process; of the subcommands only pretrain "
                              f"runs under torchrun (WORLD_SIZE={distributed.env_world_size()})")
        with distributed.process_group(device):
            _refuse_overwrite(name, args, clear=False)  # every rank checks before rank 0 clears anything

            def make():
                _refuse_overwrite(name, args, clear=True)
                # a module whose --out names its output file keeps its run directory under runs/<command>/
                return make_run_dir(name, args.name, None if getattr(module, "OUT_IS_FILE", False) else args.out)

            run_dir = distributed.from_main(make)  # rank 0's dir
            if config is not None and distributed.is_main():
                run_dir.save_config(config)
            return int(module.run(args, config, run_dir) or 0)
    except InputError as err:  # ConfigError, CheckpointError, DatasetError, SceneError, ScenarioFileError
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"focalad-rl {name}: interrupted", file=sys.stderr)
        return 130


def _device(args, config) -> torch.device | None:
    """The run's torch device when its config has one: ``--device`` overrides the config."""
    if config is None or not hasattr(config, "device"):
        return None
    if getattr(args, "device", None):
        config.device = args.device
    return resolve_device(config.device)


def _refuse_overwrite(name: str, args, clear: bool) -> None:
    """A resumable command's ``--out`` / ``--name`` that already holds a run: refuse, or clear it with
    ``--overwrite`` (``clear``: rank 0 only)."""
    if not hasattr(args, "overwrite") or not (args.out or args.name):
        return  # a timestamped run directory is new
    root = args.out if args.out else f"runs/{name}/{args.name}"
    refuse_overwrite(name, root, resume=getattr(args, "resume", False), overwrite=args.overwrite, clear=clear)
