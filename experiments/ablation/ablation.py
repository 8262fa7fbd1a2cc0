"""The paper's ablation table on our data: ELAI on/off, FLA on/off, k = 3/5/7, several seeds per row.

    .venv/bin/python experiments/ablation/ablation.py --data data/highway --seeds 0 1 2 --epochs 2 \
        --max-train-samples 12000 --out runs/ablation --results experiments/ablation/ablation

Each row is ``focalad-rl pretrain --config configs/ablations/<row>.yaml`` with the given seed and budget, scored
open loop on nominal-val and adversarial-val by the training run's final validation pass (the same code as
``focalad-rl evaluate``). Writes ``<results>.json`` (every run) and ``<results>.md`` (mean ± std over seeds).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROWS = ("focalad", "no-fla", "no-elai", "k3", "k7")
LABELS = {"focalad": "ELAI + FLA, k=5 (FocalAD)", "no-fla": "ELAI, no FLA, k=5", "no-elai": "no ELAI, no FLA",
          "k3": "ELAI + FLA, k=3", "k7": "ELAI + FLA, k=7"}
COLUMNS = (("nominal-val", "planning.stp3.l2_avg", "nominal L2 avg (m)", 1.0),
           ("nominal-val", "planning.stp3.collision_avg", "nominal col. avg (%)", 100.0),
           ("adversarial-val", "planning.stp3.l2_avg", "adv. L2 avg (m)", 1.0),
           ("adversarial-val", "planning.stp3.collision_avg", "adv. col. avg (%)", 100.0),
           ("adversarial-val", "motion.min_ade", "adv. minADE (m)", 1.0),
           ("adversarial-val", "motion.epa", "adv. EPA", 1.0),
           ("adversarial-val", "topk_recall", "adv. top-k recall", 1.0))


def run_row(row: str, seed: int, args) -> dict:
    out = args.out / f"{row}-s{seed}"
    cmd = [sys.executable, "-m", "focalad_rl", "pretrain", "--config", f"configs/ablations/{row}.yaml",
           "--out", str(out), "--set", f"data={args.data}", "--set", f"seed={seed}", "--set",
           f"optim.epochs={args.epochs}", "--set", f"max_train_samples={args.max_train_samples}",
           "--set", "progress=false", "--set", "threads=1", "--set", "verify_data=false"]
    started = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    metrics = json.loads((out / "metrics.json").read_text())
    return {"row": row, "seed": seed, "wall_s": time.perf_counter() - started, "val": metrics["val"],
            "command": " ".join(cmd[1:])}


def table(runs: list[dict]) -> str:
    header = "| configuration | " + " | ".join(c[2] for c in COLUMNS) + " | seeds |"
    lines = [header, "|---|" + "---:|" * len(COLUMNS) + "---:|"]
    for row in ROWS:
        mine = [r for r in runs if r["row"] == row]
        if not mine:
            continue
        cells = []
        for split, key, _, scale in COLUMNS:
            values = [scale * r["val"][split][key] for r in mine if r["val"][split][key] == r["val"][split][key]]
            if not values:
                cells.append("–")
                continue
            spread = statistics.stdev(values) if len(values) > 1 else 0.0
            cells.append(f"{statistics.mean(values):.3f} ± {spread:.3f}")
        lines.append(f"| {LABELS[row]} | " + " | ".join(cells) + f" | {len(mine)} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="data/highway")
    parser.add_argument("--rows", nargs="*", default=list(ROWS), choices=ROWS)
    parser.add_argument("--seeds", nargs="*", type=int, default=[0, 1, 2])
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--max-train-samples", type=int, default=12000)
    parser.add_argument("--out", type=Path, default=Path("runs/ablation"))
    parser.add_argument("--results", type=Path, default=Path("experiments/ablation/ablation"))
    args = parser.parse_args()
    runs = []
    for seed in args.seeds:  # seed-major, so an interrupted sweep still has every row for the first seeds
        for row in args.rows:
            runs.append(run_row(row, seed, args))
            print(json.dumps({k: runs[-1][k] for k in ("row", "seed", "wall_s")}), flush=True)
    args.results.parent.mkdir(parents=True, exist_ok=True)
    args.results.with_suffix(".json").write_text(json.dumps(runs, indent=1))
    text = table(runs)
    command = " ".join(sys.argv)
    args.results.with_suffix(".md").write_text(
        "# Ablation (open loop, stp3 convention)\n\n"
        f"Command: `{command}`\n\n"
        f"{args.epochs} epochs on the first {args.max_train_samples} nominal-train samples per run; mean ± std "
        f"over seeds {args.seeds}. Raw runs: `{args.results.with_suffix('.json').name}`.\n\n{text}\n")
    print(text)


if __name__ == "__main__":
    main()
