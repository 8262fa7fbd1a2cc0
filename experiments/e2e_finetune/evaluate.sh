#!/usr/bin/env bash
# Scores the study's checkpoints on the VALIDATION block (closed-loop seeds 500000+), beside the shipped planners
# and the PPO-free references, at difficulty D (default 1.0); writes experiments/e2e_finetune/results/val_dD.*.
#   bash experiments/e2e_finetune/evaluate.sh [D] [EPISODES]
set -euo pipefail
cd "$(dirname "$0")/../.."
D=${1:-1.0}
N=${2:-40}
RUNS=runs/finetune/e2e-study
OUT=experiments/e2e_finetune/results
mkdir -p "$OUT"
EVAL=".venv/bin/focalad-rl evaluate --checkpoint pretrained/focalad-highway --closed-loop nominal adversarial --protocol validation --episodes $N --workers 2 --set closed_loop.difficulty=$D --baselines e2e-s0=$RUNS/e2e-s0/checkpoints/last scene-s0=$RUNS/scene-s0/checkpoints/last pretrained/focalad-highway-ppo escape-rule idm-mobil-planner idm-planner lookahead-expert --out runs/evaluate/e2e-study-val-d$D"
$EVAL > "$OUT/val_d$D.txt"
cp runs/evaluate/e2e-study-val-d$D/metrics.json "$OUT/val_d$D.json"
.venv/bin/python scripts/finetune_results.py "$OUT/val_d$D.json" --out "$OUT/val_d$D.md" \
  --title "Validation block, difficulty $D: end-to-end vs head-only fine-tuning (seed 0)" \
  --paired scene-s0:e2e-s0 focalad-highway:e2e-s0 focalad-highway-ppo:e2e-s0 escape-rule:e2e-s0 \
  --commands "$EVAL"
