"""``focalad-rl baseline-sb3``: a stable-baselines3 PPO baseline from scratch.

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
    print(f"sb3 PPO ({config.variant}) on {config.env_id}: {metrics['timesteps']} steps in {metrics['wall_s']} s; "
          f"mean training return {metrics['train']['mean_return']}")
    if "closed_loop" in metrics:
        for name, result in metrics["closed_loop"]["policies"].items():
            print(f"\n## {name} closed loop\n")
            print(format_closed_loop_table(result["table"]))
    print(f"\nmodel: {metrics['model']} (evaluate it with --baselines {run_dir.root}: loads "
          f"{Path(metrics['policy_spec']).name} + weights, no pickle)\nmetrics: {run_dir.metrics_path}")
    return 0
