"""The ``focalad-rl`` command: ``collect | pretrain | dagger | finetune | evaluate | attention | mine | report | demo |
bench``.

Each subcommand lives in its own module of :mod:`focalad_rl.commands` (the CLI layer: arguments, printing,
exit status; the work itself is in the packages below it) exposing ``CONFIG`` (a config dataclass, optional),
``add_arguments(parser)`` (optional), ``REMOVED_FLAGS`` ({flag: what to write instead}, optional: the flag is
refused in one line) and ``run(args, config, run_dir) -> int``. Every subcommand takes
``--config FILE``, ``--set key=value`` (repeatable), ``--out DIR`` and ``--name NAME``; its outputs go under one run
directory with the resolved config. A subcommand whose config has a ``device`` field also takes
``--device auto|cpu|cuda``, checked before any work.

This module only parses: it reads no torch, so ``focalad-rl --help`` answers at once. Two modules are loaded by
name, and only once a subcommand runs: the chosen subcommand's (:data:`COMMANDS`) and :data:`LAUNCHER`
(focalad_rl/launch.py: config, device, torchrun process group, run directory). tests/test_layers.py reads both
tables as imports of this module, so the layer rule sees them.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from dataclasses import dataclass, fields, is_dataclass

DEVICE_CHOICES = ("auto", "cpu", "cuda")
#: runs a parsed subcommand; imports torch, so it is loaded by name when a subcommand runs, not with this module
LAUNCHER = "focalad_rl.launch"


@dataclass(frozen=True)
class Command:
    module: str
    help: str


COMMANDS: dict[str, Command] = {
    "collect": Command("focalad_rl.commands.collect", "roll out the expert and write dataset shards"),
    "pretrain": Command("focalad_rl.commands.pretrain", "imitation pretraining of FocalAD (motion + FLA + plan)"),
    "dagger": Command("focalad_rl.commands.dagger", "on-policy imitation: roll out, relabel with the lookahead "
                      "expert, retrain"),
    "finetune": Command("focalad_rl.commands.finetune", "PPO fine-tuning with torchrl, keeping the imitation prior"),
    "evaluate": Command("focalad_rl.commands.evaluate", "open-loop and closed-loop metrics of a checkpoint"),
    "attention": Command("focalad_rl.commands.attention", "where a checkpoint's ELAI looks in closed loop (alpha "
                         "share and top-k recall of the adversary and the target lane's follower)"),
    "mine": Command("focalad_rl.commands.mine", "search adversary parameters for certified failures of a policy"),
    "report": Command("focalad_rl.commands.report", "before-and-after robustness report"),
    "demo": Command("focalad_rl.commands.demo", "the main job on the shipped defaults (what `make demo` runs)"),
    "bench": Command("focalad_rl.commands.bench", "run the speed benchmarks under benchmarks/"),
    "baseline-sb3": Command("focalad_rl.commands.baseline_sb3", "stable-baselines3 PPO baseline (from scratch or a clone)"),
    "baseline-stock": Command("focalad_rl.commands.baseline_stock", "SB3 DQN or PPO in highway-env's own env, with "
                              "highway-env's documented settings"),
}


class NotImplementedYet(Exception):
    pass


def _load(name: str):
    command = COMMANDS[name]
    try:
        return importlib.import_module(command.module)
    except ModuleNotFoundError as err:
        if err.name is not None and command.module.startswith(err.name):
            raise NotImplementedYet(
                f"focalad-rl {name}: not available in this install (module {err.name} is missing)") from None
        raise


def _top_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="focalad-rl",
        description="RL fine-tuning framework for the FocalAD driving planner.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="subcommands:\n" + "\n".join(f"  {n:<10} {c.help}" for n, c in COMMANDS.items())
        + "\n\nRun `focalad-rl SUBCOMMAND --help` for its options.",
    )
    parser.add_argument("command", choices=list(COMMANDS), metavar="SUBCOMMAND", help=", ".join(COMMANDS))
    return parser


def _sub_parser(name: str, module) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=f"focalad-rl {name}", description=COMMANDS[name].help)
    parser.add_argument("--config", metavar="FILE", help="YAML config file (defaults apply to missing keys)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="dotted override, e.g. --set ppo.lr=1e-5 (repeatable)")
    parser.add_argument("--out", metavar="DIR", help=f"run directory (default runs/{name}/<name>)"
                        if not getattr(module, "OUT_IS_FILE", False) else "output file (the run directory is "
                        f"runs/{name}/<name>)")
    parser.add_argument("--name", help="run name under runs/<command>/ (default: a timestamp)")
    if module is not None and hasattr(module, "add_arguments"):
        module.add_arguments(parser)
    for flag, instead in getattr(module, "REMOVED_FLAGS", {}).items():
        parser.add_argument(flag, nargs="*", action=_Removed, help=argparse.SUPPRESS, instead=instead)
    if any(action.dest == "resume" for action in parser._actions):  # resumable: never clobber a run silently
        parser.add_argument("--overwrite", action="store_true",
                            help="replace the run already in --out (its checkpoints, logs and metrics.json) "
                                 "instead of refusing; without it, continue that run with --resume")
    if _has_device(getattr(module, "CONFIG", None)):
        parser.add_argument("--device", choices=DEVICE_CHOICES, help="override config device")
    return parser


class _Removed(argparse.Action):
    """A flag that was removed: one line saying what to write instead, exit status 2 (before any work)."""

    def __init__(self, *args, instead: str, **kwargs):
        self.instead = instead
        super().__init__(*args, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        parser.exit(2, f"error: {parser.prog}: {option_string} was removed; write {self.instead}\n")


def _has_device(schema) -> bool:
    return schema is not None and is_dataclass(schema) and any(f.name == "device" for f in fields(schema))


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        _top_parser().print_help()
        return 0 if argv else 2
    name = argv[0]
    if name not in COMMANDS:
        _top_parser().parse_args(argv[:1])  # prints the usage error and exits 2
    try:
        module = _load(name)
    except NotImplementedYet as err:
        if any(a in ("-h", "--help") for a in argv[1:]):
            _sub_parser(name, None).print_help()
        print(str(err), file=sys.stderr)
        return 2
    args = _sub_parser(name, module).parse_args(argv[1:])
    return importlib.import_module(LAUNCHER).run(name, module, args)


if __name__ == "__main__":
    raise SystemExit(main())
