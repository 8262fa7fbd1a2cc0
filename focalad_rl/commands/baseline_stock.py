"""``focalad-rl baseline-stock``: SB3 DQN or PPO trained in highway-env's own env with highway-env's settings.

The training: :mod:`focalad_rl.algos.sb3_stock`; playing the result: :mod:`focalad_rl.evaluation.stock_agent`
(``focalad-rl evaluate --closed-loop stock:highway-v0 --baselines RUN_DIR``).
"""

from __future__ import annotations

from focalad_rl.algos.sb3_stock import StockAgentConfig, train_stock_agent

CONFIG = StockAgentConfig


def run(args, config: StockAgentConfig, run_dir) -> int:
    metrics = train_stock_agent(config, run_dir.root)
    run_dir.write_metrics(metrics)
    print(f"sb3 {config.algo.upper()} on stock {config.env_id}: {metrics['timesteps']} steps in {metrics['wall_s']} s "
          f"({metrics['steps_per_s']} steps/s); last {metrics['train']['episodes_in_buffer']} training episodes: "
          f"mean return {metrics['train']['mean_return']}, mean length {metrics['train']['mean_length']} decisions")
    print(f"model: {metrics['model']} (evaluate it with --closed-loop stock:<id> --baselines {run_dir.root}: "
          f"loads {metrics['agent_spec']}, no pickle)\nmetrics: {run_dir.metrics_path}")
    return 0
