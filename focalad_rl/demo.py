"""``focalad-rl demo``: the main job on the shipped defaults.

It runs each pipeline stage that exists (collect → pretrain → finetune → evaluate → report) and says plainly
which stages are not built yet; it never prints a number it did not compute.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from focalad_rl.config import param

STAGES = (
    ("collect", "focalad_rl.data.collect"),
    ("pretrain", "focalad_rl.algos.pretrain"),
    ("finetune", "focalad_rl.algos.finetune"),
    ("evaluate", "focalad_rl.evaluate"),
    ("report", "focalad_rl.report.build"),
)


@dataclass
class DemoConfig:
    quick: bool = param(False, doc="the ≤3 minute variant")
    seed: int = param(0, low=0, doc="seed of the held-out demo episodes")


CONFIG = DemoConfig


def add_arguments(parser) -> None:
    parser.add_argument("--quick", action="store_true", help="the short variant (same as --set quick=true)")


def _available(module: str) -> bool:
    try:
        importlib.import_module(module)
        return True
    except ModuleNotFoundError as err:
        if err.name is not None and module.startswith(err.name):
            return False
        raise


def run(args, config: DemoConfig, run_dir) -> int:
    missing = [name for name, module in STAGES if not _available(module)]
    if missing:
        print("focalad-rl demo: the pipeline is not complete yet; stages still to be built: "
              + ", ".join(missing))
        print("Nothing was trained or evaluated, so this demo reports no results.")
        print(f"(run directory: {run_dir.root})")
        return 0
    raise NotImplementedError("all stages exist but the demo job is not wired yet (issue 6)")
