"""The study's training runs side by side: frames/s, in-training validation, and the last batches' per-term
gradient norms and what the policy executed (from each run's metrics.json).

    .venv/bin/python experiments/e2e_finetune/training_summary.py scene-s0=runs/finetune/e2e-study/scene-s0 \
        e2e-s0=runs/finetune/e2e-study/e2e-s0 --out experiments/e2e_finetune/results/training.md
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

KEYS = ("grad_norm_policy", "grad_norm_kl", "grad_norm_anchor", "grad_norm_bc", "grad_norm_hindsight_score", "grad_norm_gaps", "grad_norm_gap_group", "grad_norm_unsafe_lane",
        "grad_norm_actor", "grad_norm_encoder",
        "grad_norm_elai", "grad_norm_planner", "first_ratio_max_dev", "kl_prior", "anchor_kl", "bc_total", "bc_plan",
        "bc_fla", "hindsight_bce", "hindsight_critical", "gap_abs_error", "unsafe_lane_mass", "explained_variance", "executed_acceleration", "braking_share", "lane_left_share",
        "lane_right_share", "failure_rate", "pool_refresh_s", "pool_blocking_s")
LAST = 5  # batches averaged at the end of each run


def mean(values):
    values = [v for v in values if isinstance(v, (int, float)) and not math.isnan(v)]
    return sum(values) / len(values) if values else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="LABEL=RUN_DIR")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    rows = {}
    for item in args.runs:
        label, run = item.split("=", 1)
        metrics = json.loads((Path(run) / "metrics.json").read_text())
        history = metrics["history"]
        row = {"frames": metrics["frames"], "wall_s": round(metrics["wall_s"]),
               "frames_per_s": metrics["frames"] / metrics["wall_s"]}
        row |= {f"eval_{e['frames']}": e["deterministic_failure_rate"] for e in metrics["evaluations"]}
        row |= {key: mean([h.get(key) for h in history[-LAST:]]) for key in KEYS}
        rows[label] = row
    keys = list(dict.fromkeys(k for row in rows.values() for k in row))
    title = (f"Training summary (last {LAST} batches averaged; eval_F = deterministic failure on the in-training "
             "episodes, 4 per scenario, seeds 400000+, after F frames)")
    lines = [title, "",
             "Command: `.venv/bin/python experiments/e2e_finetune/training_summary.py " + " ".join(args.runs)
             + f" --out {args.out}`", "", "| | " + " | ".join(rows) + " |", "|---|" + "---:|" * len(rows)]
    for key in keys:
        cells = []
        for row in rows.values():
            value = row.get(key)
            cells.append("–" if value is None else f"{value:.4g}" if isinstance(value, float) else str(value))
        lines.append(f"| {key} | " + " | ".join(cells) + " |")
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
