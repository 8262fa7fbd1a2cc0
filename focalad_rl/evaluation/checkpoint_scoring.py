"""Scoring a checkpoint the way ``focalad-rl evaluate`` does, for it and for the report.

:class:`EvaluateConfig` (batch size, device, threads, dataset checks, closed-loop protocol, env section),
:func:`evaluate_checkpoint` (open-loop metrics per dataset split) and :func:`tested_weights` (the SHA-256 a
test-log entry records for a policy). The command line around them is focalad_rl/commands/evaluate.py.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from focalad_rl.checkpoint import load_checkpoint, load_refinement
from focalad_rl.config import param
from focalad_rl.data.dataset import open_split
from focalad_rl.envs.config import check_env_section
from focalad_rl.evaluation.closed_loop import OWN_ENV_KEYS, ClosedLoopConfig
from focalad_rl.evaluation.escape_rule import EscapeRulePolicy
from focalad_rl.evaluation.open_loop import evaluate_open_loop
from focalad_rl.evaluation.policies import FocalADPolicy
from focalad_rl.evaluation.scenario_file import weights_sha256
from focalad_rl.process_setup import resolve_device, seed_everything


@dataclass
class EvaluateConfig:
    batch_size: int = param(256, low=1, doc="open-loop batch size")
    device: str = param("auto", choices=("auto", "cpu", "cuda"),
                        doc="open- and closed-loop device; auto = cuda when available")
    threads: int = param(2, low=1, high=256, doc="torch CPU threads")
    verify_data: bool = param(True, doc="check shard checksums when opening the dataset")
    closed_loop: ClosedLoopConfig = field(default_factory=ClosedLoopConfig)
    env: dict[str, Any] = param(default_factory=dict,  # noqa: RUF009
                                doc="further env config of the closed-loop episodes (envs/config.py: reward "
                                    "weights, detection_noise, …), as finetune's env section; difficulty and "
                                    "duration are closed_loop's, adversary a mined draw's, ego_driver and "
                                    "action the policy's")

    def __post_init__(self) -> None:
        # the env layer's validator (ConfigError): a typo fails before any model loads or episode runs
        check_env_section(self.env, OWN_ENV_KEYS, "evaluate")


def evaluate_checkpoint(checkpoint: str, data: str, splits: list[str], config: EvaluateConfig) -> dict:
    """Open-loop metrics of ``checkpoint`` on each split: {split: flat metrics dict}."""
    seed_everything(0, config.threads)
    device = resolve_device(config.device)
    model, info, extra = load_checkpoint(checkpoint, map_location=device)
    refinement = load_refinement(model, info, extra)  # a fine-tuned checkpoint is scored on what it executes
    return {split: evaluate_open_loop(model, open_split(data, split, verify=config.verify_data),
                                      config.batch_size, device, source=f"{checkpoint} on {split}",
                                      refinement=refinement.cpu() if refinement is not None else None)
            for split in splits}  # the head reads the outputs open_loop has moved to the CPU


def tested_weights(policy) -> str | None:
    """SHA-256 of the weights ``policy`` acts with (a FocalAD or SB3 policy, or a rule on a checkpoint's plan
    such as the escape rule); ``None`` for a rule or a privileged planner."""
    if isinstance(policy, EscapeRulePolicy):
        return weights_sha256(FocalADPolicy(policy.checkpoint))
    return weights_sha256(policy)
