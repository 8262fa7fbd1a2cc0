"""``focalad-rl report``: the before-and-after robustness report of a fine-tuning.

The builder: :mod:`focalad_rl.report.build`.

    focalad-rl report --before pretrained/focalad-highway --after runs/finetune/x/checkpoints/last \\
        --baselines no-elai=runs/pretrain/no-elai/checkpoints/last --data data/highway \\
        --run runs/finetune/x --out reports/x
"""

from __future__ import annotations

import shlex

from focalad_rl.commands.evaluate import add_baselines_argument, parse_baselines
from focalad_rl.config import ConfigError
from focalad_rl.report.build import RESERVED_NAMES, ReportConfig, build_report

CONFIG = ReportConfig
#: flags that were removed: the CLI refuses them in one line saying what to write (focalad_rl/cli.py)
REMOVED_FLAGS = {"--baseline": "--baselines POLICY|LABEL=POLICY ... (as evaluate)"}


def add_arguments(parser) -> None:
    parser.add_argument("--before", required=True,
                        help="checkpoint before fine-tuning (e.g. the pretrained one)")
    parser.add_argument("--after", required=True, help="checkpoint after fine-tuning")
    add_baselines_argument(parser)
    parser.add_argument("--after-seed", action="append", default=[], metavar="CKPT",
                        help="the same fine-tune from another training seed: scored open loop (rows after-seed1, "
                             "...), so open-loop findings need the change beyond the seed spread (repeatable)")
    parser.add_argument("--data", help="dataset root for the open-loop tables (omitted: closed loop only)")
    parser.add_argument("--run", help="fine-tuning run directory, for the training curves")
    parser.add_argument("--episodes", type=int, help="closed-loop episodes per scenario (overrides config)")
    parser.add_argument("--workers", type=int, help="closed-loop worker processes (overrides config)")
    parser.add_argument("--no-cache", action="store_true", help="evaluate everything afresh")


def run(args, config: ReportConfig, run_dir) -> int:
    if args.episodes is not None:
        config.closed_loop.episodes_per_scenario = args.episodes
    if args.workers is not None:
        config.closed_loop.workers = args.workers
    if args.no_cache:
        config.cache = False
    items = args.baselines
    try:  # evaluate's rule; the report's own rows are taken
        taken = {name: "the report's own row" for name in RESERVED_NAMES}
        taken.update({f"after-seed{i}": "--after-seed" for i in range(1, len(args.after_seed) + 1)})
        baselines = {policy.name: word for word, policy in parse_baselines(items, taken=taken)}
    except ValueError as err:
        raise ConfigError(f"report: {err}") from None
    for empty in (run_dir.logs, run_dir.checkpoints):  # the CLI makes them for every command; unused here
        if empty.is_dir() and not any(empty.iterdir()):
            empty.rmdir()
    command = shlex.join(["focalad-rl", "report", "--before", args.before, "--after", args.after,
                          *[f"--baselines={b}" for b in items],
                          *[f"--after-seed={b}" for b in args.after_seed],
                          *(["--data", args.data] if args.data else []),
                          *(["--run", args.run] if args.run else []), "--out", str(run_dir.root),
                          *(["--config", args.config] if args.config else []),
                          *[f"--set={o}" for o in args.overrides]])
    metrics = build_report(args.before, args.after, baselines, args.data, args.run, run_dir.root, config,
                           command, after_seeds=args.after_seed)
    for finding in metrics["findings"][:4]:
        print(f"  {finding['text']}")
    print(f"report: {run_dir.root / 'index.html'} (also report.md, metrics.json)")
    return 0
