"""The deterministic and the stochastic policy of a fine-tuned checkpoint on the standard closed-loop suite.

    .venv/bin/python experiments/finetune_recipes/stochastic_eval.py pretrained/focalad-highway-ppo --difficulty 1.0 --episodes 40 \
        --out experiments/finetune_recipes/results/stochastic_d1.0.json

Fine-tuning collects with the stochastic policy (sampled mode and refinement) and the checkpoint executes the
deterministic one (argmax mode, mean refinement); both play the same held-out episodes (seeds 500000+). The
sampling is seeded per worker process, so a rerun repeats it exactly with ``--workers 1`` only. Writes the ``compare_closed_loop`` result and prints the failure rates.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from focalad_rl.evaluation.closed_loop import compare_closed_loop
from focalad_rl.evaluation.policies import FocalADPolicy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("--difficulty", type=float, default=1.0)
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0, help="seed of the stochastic policy's sampling")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    policies = [FocalADPolicy(args.checkpoint, name="deterministic"),
                FocalADPolicy(args.checkpoint, name="stochastic", stochastic=True, seed=args.seed)]
    result = compare_closed_loop(policies, episodes_per_scenario=args.episodes, difficulty=args.difficulty,
                                 workers=args.workers)
    args.out.write_text(json.dumps({"checkpoint": args.checkpoint, "closed_loop": result}, indent=1) + "\n")
    for name, entry in result["policies"].items():
        table = entry["table"]
        print(f"{name}: adversarial failure {100 * table['adversarial']['failure']['rate']:.1f}%, nominal "
              f"{100 * table['scenarios']['nominal']['failure']['rate']:.1f}%")


if __name__ == "__main__":
    main()
