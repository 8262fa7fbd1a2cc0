"""Training summary of fine-tuning runs: one row per run, and the held-out failure curve of each.

    .venv/bin/python experiments/finetune_recipes/finetune_runs.py LABEL=RUN_DIR [LABEL=RUN_DIR ...] --out experiments/finetune_recipes/results/LABEL_training.md

Reads each run's ``metrics.json`` (``focalad-rl finetune``). The row gives frames, wall time and speed, the
critic's explained variance (mean of the last 5 batches, measured before each update), the prior KL, what the
policy executed over the last 5 batches (mean acceleration refinement, share of decisions braking harder than
2 m/s², σ, and for a lane-changing head the share of decisions changing lane), and the training-mixture failure rate (stochastic policy, ended episodes). The curve tables give the
held-out failure rate of the deterministic and of the stochastic policy at every in-training evaluation.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from pathlib import Path


def last_mean(history: list[dict], key: str, n: int = 5) -> float:
    values = [h[key] for h in history[-n:] if isinstance(h.get(key), (int, float)) and math.isfinite(h[key])]
    return statistics.fmean(values) if values else float("nan")


def lane_shares(history: list[dict]) -> str:
    """'left / right' share of decisions changing lane, first batch → mean of the last 5, or '–' without lanes."""
    if not history or "lane_left_share" not in history[0]:
        return "–"
    first = f"{history[0]['lane_left_share']:.3f} / {history[0]['lane_right_share']:.3f}"
    return f"{first} → {last_mean(history, 'lane_left_share'):.3f} / {last_mean(history, 'lane_right_share'):.3f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", metavar="LABEL=RUN_DIR")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--title", default="Fine-tuning runs: training summary")
    args = parser.parse_args()

    lines = [f"# {args.title}", "",
             ("| run | frames | wall (s) | frames/s | EV (last 5) | KL prior (last 5) | executed accel. (m/s², last 5)"
             " | braking share (last 5) | σ accel. | lane changes left / right (first → last 5) | train failure (last 5)"
             " | held-out failure det. / stoch. (last) |"),
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    curves = []
    for spec in args.runs:
        label, _, run_dir = spec.partition("=")
        run = json.loads((Path(run_dir) / "metrics.json").read_text())
        history, evaluations = run["history"], run.get("evaluations", [])
        sigma = math.exp(history[-1]["log_std"][0]) if history and history[-1].get("log_std") else float("nan")
        final = evaluations[-1] if evaluations else {}
        lines.append(
            f"| {label} | {run['frames']} | {run['wall_s']:.0f} | {run['frames_per_s']:.1f} | "
            f"{last_mean(history, 'explained_variance'):.2f} | {last_mean(history, 'kl_prior'):.3f} | "
            f"{last_mean(history, 'executed_acceleration'):+.2f} | {last_mean(history, 'braking_share'):.3f} | "
            f"{sigma:.2f} | {lane_shares(history)} | {last_mean(history, 'failure_rate'):.2f} | "
            f"{final.get('deterministic_failure_rate', float('nan')):.2f} / "
            f"{final.get('stochastic_failure_rate', float('nan')):.2f} |")
        if evaluations:
            n = evaluations[0].get("deterministic_episodes", 0)
            curves += ["", f"### {label}: held-out failure rate during training ({n} episodes per point)", "",
                       "| frames | deterministic | stochastic |", "|---:|---:|---:|"]
            curves += [f"| {e['frames']} | {e['deterministic_failure_rate']:.2f} | {e['stochastic_failure_rate']:.2f} |"
                       for e in evaluations]
    lines += curves
    args.out.write_text("\n".join(lines) + "\n")
    print(args.out.read_text())


if __name__ == "__main__":
    main()
