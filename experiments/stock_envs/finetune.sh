#!/usr/bin/env bash
# Our head recipe fine-tuned in stock highway-fast-v0 (behind our interface) from the shipped planner, at the SB3
# anchors' frame budgets (2e4 and 6e4 decisions), 3 seeds: configs/finetune_stock.yaml.
#   nohup experiments/stock_envs/finetune.sh > runs/stock-finetune.log 2>&1 &
# Writes runs/finetune/stock/head-<frames>-s<seed>/ (a run holding metrics.json is skipped).
set -euo pipefail
cd "$(dirname "$0")/../.."
FOCALAD=${FOCALAD:-.venv/bin/focalad-rl}
mkdir -p runs/finetune/stock
for frames in ${FRAMES:-20000 60000}; do for seed in ${SEEDS:-1 2 3}; do
  run=runs/finetune/stock/head-$frames-s$seed
  [[ -e $run/metrics.json ]] && { echo "skip $run"; continue; }
  echo "$(date -u +%FT%TZ) start $run"
  $FOCALAD finetune --config configs/finetune_stock.yaml --init pretrained/focalad-highway-ppo --out "$run" \
    --set ppo.total_frames="$frames" --set ppo.seed="$seed" --set progress=false > "$run.log" 2>&1 \
    || echo "FAILED $run (see $run.log)"
  echo "$(date -u +%FT%TZ) end $run"
done; done
