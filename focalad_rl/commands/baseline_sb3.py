"""``focalad-rl baseline-sb3``: a stable-baselines3 PPO baseline, from scratch or from a behaviour clone.

The training: :mod:`focalad_rl.algos.sb3_baseline`.
"""

from __future__ import annotations

from pathlib import Path

from focalad_rl.algos.sb3_baseline import SB3BaselineConfig, train_sb3_baseline
from focalad_rl.metrics.table import format_closed_loop_table

CONFIG = SB3BaselineConfig


def run(args, config: SB3BaselineConfig, run_dir) -> int:
    metrics = train_sb3_baseline(config, run_dir.root)
    run_dir.write_metrics(metrics)
    if "bc" in metrics:
        bc = metrics["bc"]
        val = f", val {bc['before']['val_mse']:.4f} → {bc['after']['val_mse']:.4f}" if "val_mse" in bc["after"] else ""
        print(f"behaviour cloning on {bc['train_samples']} samples of {config.bc_data} ({config.bc_epochs} epochs, "
              f"{bc['wall_s']} s): action-mean MSE train {bc['before']['train_mse']:.4f} → "
              f"{bc['after']['train_mse']:.4f}{val}")
    print(f"sb3 PPO ({config.variant}) on {config.env_id}: {metrics['timesteps']} steps in {metrics['wall_s']} s; "
          f"mean training return {metrics['train']['mean_return']}")
    if "closed_loop" in metrics:
        for name, result in metrics["closed_loop"]["policies"].items():
            print(f"\n## {name} closed loop\n")
            print(format_closed_loop_table(result["table"]))
    print(f"\nmodel: {metrics['model']} (evaluate it with --baselines {run_dir.root}: loads "
          f"{Path(metrics['policy_spec']).name} + weights, no pickle)\nmetrics: {run_dir.metrics_path}")
    return 0
