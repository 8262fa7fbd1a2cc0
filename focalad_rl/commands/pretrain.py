"""``focalad-rl pretrain``: imitation pretraining of FocalAD (the loop: :mod:`focalad_rl.algos.pretrain`).

    focalad-rl pretrain --config configs/pretrain.yaml --set data=data/highway --out runs/pretrain/focalad
    torchrun --nproc-per-node N -m focalad_rl pretrain ...   # data-parallel (docs/scaling.md)

Exit status 1 when the run gave up on non-finite steps; 130/143 on SIGINT/SIGTERM, with the resume command.
"""

from __future__ import annotations

import sys

from focalad_rl import distributed
from focalad_rl.algos.pretrain import PretrainConfig, pretrain
from focalad_rl.signals import resume_command, stop_message

CONFIG = PretrainConfig
DATA_PARALLEL = True  # the CLI lets torchrun start several copies of this command (see the module docstring)


def add_arguments(parser) -> None:
    parser.add_argument("--resume", action="store_true", help="continue from the run's checkpoints/last")


def run(args, config: PretrainConfig, run_dir) -> int:
    try:
        metrics = pretrain(config, run_dir, resume=getattr(args, "resume", False))
    except FloatingPointError as err:  # the run gave up on NaNs; the message names the intact checkpoint
        if not distributed.is_main():
            return 0  # see below
        print(f"error: {err}", file=sys.stderr)
        return 1
    if not distributed.is_main():
        return 0  # rank 0's code is the run's; a failing rank makes torchrun kill rank 0 before it reports
    if metrics.get("stopped"):
        again = resume_command("pretrain", run_dir.root)
        if distributed.world_size() > 1:  # a data-parallel run resumes under torchrun too
            again = again.replace("focalad-rl", f"torchrun --nproc-per-node {distributed.world_size()} -m "
                                                "focalad_rl", 1)
        print(stop_message("pretrain", metrics["stopped"], run_dir.checkpoints / "last",
                           f"epoch {metrics['epoch'] + 1} batch {metrics['batch']} (step {metrics['steps']})",
                           again), file=sys.stderr)
        return metrics["exit_code"]
    if metrics.get("already_finished"):
        print(f"pretrain: {run_dir.root} already finished {metrics['epochs']} epochs; nothing to resume, "
              f"{run_dir.metrics_path} kept")
        return 0
    took = f"{metrics['wall_s']:.0f} s" if metrics["wall_s"] is not None else "no new steps"
    print(f"pretrain: done ({took}); checkpoint {run_dir.checkpoints / 'last'}")
    for split in config.val_splits:
        m = metrics["val"][split]
        print(f"  {split}: L2 avg {m['planning.stp3.l2_avg']:.3f} m, collision avg "
              f"{100 * m['planning.stp3.collision_avg']:.2f}%, minADE {m['motion.min_ade']:.3f} m")
    return 0
