"""``focalad-rl attention``: where a FocalAD checkpoint's ELAI looks in closed loop.

    focalad-rl attention --checkpoint pretrained/focalad-highway pretrained/focalad-highway-ppo \
        --episodes 20 --set closed_loop.difficulty=1.0 --out runs/attention/shipped

Each checkpoint plays the closed-loop protocol of ``focalad-rl evaluate`` (same seeds, difficulty, duration;
``closed_loop`` section) acting as it does there, and at every decision the α mass and top-k membership of the
scenario's adversary and of the car behind in the lane the ego changes into are read
(:mod:`focalad_rl.evaluation.attention`). Writes ``metrics.json`` ({"checkpoints": {name: the result of
:func:`~focalad_rl.evaluation.attention.measure_attention`}}) and ``attention.md`` (the table of
:func:`focalad_rl.metrics.table.format_attention_table`), and prints the table.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

from focalad_rl.checkpoint import read_checkpoint_info
from focalad_rl.config import ConfigError, param
from focalad_rl.envs.config import check_env_section
from focalad_rl.evaluation.attention import DEFAULT_RANGE_M, measure_attention
from focalad_rl.evaluation.closed_loop import OWN_ENV_KEYS, ClosedLoopConfig, held_out_seeds, suite_scenarios
from focalad_rl.evaluation.policies import FocalADPolicy
from focalad_rl.metrics.table import format_attention_table


@dataclass
class AttentionConfig:
    device: str = param("cpu", choices=("auto", "cpu", "cuda"),
                        doc="where the network acts (one scene at a time: cpu is fastest)")
    threads: int = param(1, low=1, high=256, doc="torch CPU threads per process")
    range_m: float = param(DEFAULT_RANGE_M, low=1.0, high=1000.0,
                           doc="m: a target counts at a decision when its centre is this close to the ego's")
    closed_loop: ClosedLoopConfig = field(default_factory=ClosedLoopConfig)
    env: dict[str, Any] = param(default_factory=dict,  # noqa: RUF009
                                doc="further env config of the episodes (envs/config.py), as evaluate's env section; "
                                    "difficulty and duration are closed_loop's")

    def __post_init__(self) -> None:
        check_env_section(self.env, OWN_ENV_KEYS, "attention")


CONFIG = AttentionConfig


def add_arguments(parser) -> None:
    parser.add_argument("--checkpoint", nargs="+", required=True, metavar="DIR",
                        help="FocalAD checkpoint directories (model.safetensors + config.json), one row block each")
    parser.add_argument("--closed-loop", nargs="+", default=["adversarial"], metavar="SUITE",
                        help="suites or scenarios to play (default: adversarial)")
    parser.add_argument("--episodes", type=int, help="episodes per scenario (overrides closed_loop)")
    parser.add_argument("--workers", type=int, help="worker processes (overrides closed_loop)")


def run(args, config: AttentionConfig, run_dir) -> int:
    protocol = config.closed_loop
    if args.episodes is not None:
        protocol.episodes_per_scenario = args.episodes
    if args.workers is not None:
        protocol.workers = args.workers
    try:  # bad words on the command line: one line before any episode
        if protocol.episodes_per_scenario < 1 or protocol.workers < 1:
            raise ValueError("--episodes and --workers must be at least 1")
        suite_scenarios(args.closed_loop)
        held_out_seeds(protocol.episodes_per_scenario, protocol.seed_base)
        for checkpoint in args.checkpoint:
            read_checkpoint_info(checkpoint)
    except ValueError as err:
        raise ConfigError(f"attention: {err}") from None
    results = {}
    for checkpoint in args.checkpoint:
        policy = FocalADPolicy(checkpoint, threads=config.threads, device=config.device)
        if policy.name in results:
            raise ConfigError(f"attention: two checkpoints are named {policy.name!r}; give directories with "
                              "distinct names")
        results[policy.name] = measure_attention(
            policy, args.closed_loop, protocol.episodes_per_scenario, protocol.seed_base, protocol.difficulty,
            protocol.duration, config.range_m, protocol.workers, env=config.env)
    table = format_attention_table({name: r["summary"] for name, r in results.items()})
    first = next(iter(results.values()))["protocol"]
    heading = (f"ELAI attention in closed loop ({first['episodes_per_scenario']} episodes per scenario, seeds "
               f"{first['seed_base']}+, difficulty {first['difficulty']}, {first['duration']} s, targets within "
               f"{first['range_m']} m{', env ' + json.dumps(first['env']) if first.get('env') else ''})")
    (run_dir.root / "attention.md").write_text(f"# {heading}\n\n{table}\n")
    run_dir.write_metrics({"checkpoints": results})
    print(f"\n## {heading}\n\n{table}\n\nmetrics: {run_dir.metrics_path}")
    return 0
