"""``focalad-rl bench env|ppo|model|mine [SCRIPT OPTIONS]``: run one of the speed benchmarks in ``benchmarks/``.

A thin dispatcher: the script runs as its own process (it sets its own threads and environment), its JSON lines
go to stdout as they come, and everything after the benchmark's name is passed on unchanged, so
``focalad-rl bench env --json --episodes 2`` is ``python benchmarks/env_speed.py --json --episodes 2``
(``focalad-rl bench env --help`` shows the script's options; the common options, ``--out`` and ``--name``, go
before the benchmark's name). The run directory records the command and its exit
status in ``metrics.json``.

The scripts are ``benchmarks/`` of the source checkout; a wheel ships that folder as ``focalad_rl/benchmarks/``
(pyproject's package-dir), so an installed package runs the same files. Shipped paths they default to
(``configs/``, ``pretrained/``) are read from the working directory there (benchmarks/_common.py).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from focalad_rl.config import ConfigError

PACKAGE = Path(__file__).resolve().parents[1]
#: where the scripts are, first found wins: inside an installed package, then the source checkout's benchmarks/
PLACES = (PACKAGE / "benchmarks", PACKAGE.parent / "benchmarks")
#: subcommand word → script in benchmarks/
SCRIPTS = {
    "env": "env_speed.py",  # env.step of the suite, fast layer vs stock highway-env
    "ppo": "ppo_speed.py",  # our fine-tuning loop vs SB3 PPO, frames/s
    "model": "model_speed.py",  # FocalAD forward latency and training samples/s
    "mine": "mine_speed.py",  # adversary mining: episodes and certificates per second
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("benchmark", choices=list(SCRIPTS), help="which benchmark: " + ", ".join(
        f"{name} (benchmarks/{script})" for name, script in SCRIPTS.items()))
    parser.add_argument("script_args", nargs=argparse.REMAINDER, metavar="...",
                        help="options passed to the script unchanged")


def command(benchmark: str, script_args: list[str]) -> list[str]:
    """The command line that runs ``benchmark`` with ``script_args``."""
    script = next((place / SCRIPTS[benchmark] for place in PLACES if (place / SCRIPTS[benchmark]).is_file()), None)
    if script is None:
        raise ConfigError(f"bench {benchmark}: {SCRIPTS[benchmark]} is in none of "
                          f"{', '.join(str(place) for place in PLACES)} (a broken install?)")
    return [sys.executable, str(script), *script_args]


def run(args, config, run_dir) -> int:
    argv = command(args.benchmark, args.script_args)
    returncode = subprocess.run(argv, check=False).returncode
    run_dir.write_metrics({"benchmark": args.benchmark, "command": argv[1:], "returncode": returncode})
    return returncode
