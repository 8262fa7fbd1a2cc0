"""``focalad-rl finetune``: PPO fine-tuning of a pretrained FocalAD (the loop: :mod:`focalad_rl.algos.finetune`).

    focalad-rl finetune --config configs/finetune.yaml --init pretrained/focalad-highway --out runs/finetune/x

Exit status 1 when the run gave up on non-finite steps; 130/143 on SIGINT/SIGTERM, with the resume command.
"""

from __future__ import annotations

import sys

from focalad_rl.algos.finetune import FinetuneConfig, finetune
from focalad_rl.signals import resume_command, stop_message

CONFIG = FinetuneConfig


def add_arguments(parser) -> None:
    parser.add_argument("--init", default="pretrained/focalad-highway", help="pretrained checkpoint directory")
    parser.add_argument("--resume", action="store_true", help="continue from the run's checkpoints/last")


def run(args, config: FinetuneConfig, run_dir) -> int:
    try:
        metrics = finetune(config, run_dir, init=args.init, resume=args.resume)
    except FloatingPointError as err:  # the run gave up on NaNs; the message names the intact checkpoint
        print(f"error: {err}", file=sys.stderr)
        return 1
    if metrics.get("stopped"):
        print(stop_message("finetune", metrics["stopped"], run_dir.checkpoints / "last",
                           f"iteration {metrics['iterations']} ({metrics['frames']} frames)",
                           resume_command("finetune", run_dir.root, "--init", str(args.init))), file=sys.stderr)
        return metrics["exit_code"]
    if metrics.get("already_finished"):
        print(f"finetune: {run_dir.root} already finished {metrics['frames']} frames; nothing to resume, "
              f"{run_dir.metrics_path} kept")
        return 0
    print(f"finetune: {metrics['frames']} frames in {metrics['wall_s']:.0f} s "
          f"({metrics['frames_per_s']:.1f} frames/s); checkpoint {run_dir.checkpoints / 'last'}")
    return 0
