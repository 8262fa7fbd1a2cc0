#!/usr/bin/env bash
# Our recipes fine-tuned in stock highway-fast-v0 (behind our interface) at the SB3 anchors' frame budgets (2e4 and
# 6e4 decisions), 3 seeds. RECIPE=head (default): configs/finetune_stock.yaml from the shipped planner;
# RECIPE=e2e: configs/finetune_stock_e2e.yaml (FocalAD itself learns, scene-only) from the pretrained planner.
#   nohup experiments/stock_envs/finetune.sh > runs/stock-finetune.log 2>&1 &
#   RECIPE=e2e FRAMES=20000 nohup experiments/stock_envs/finetune.sh > runs/stock-finetune-e2e.log 2>&1 &
# Writes runs/finetune/stock/<recipe>-<frames>-s<seed>/ (a run that exists is skipped).
set -euo pipefail
cd "$(dirname "$0")/../.."
FOCALAD=${FOCALAD:-.venv/bin/focalad-rl}
RECIPE=${RECIPE:-head}
case $RECIPE in
  head) config=configs/finetune_stock.yaml; init=pretrained/focalad-highway-ppo ;;
  e2e) config=configs/finetune_stock_e2e.yaml; init=pretrained/focalad-highway ;;
  *) echo "unknown RECIPE '$RECIPE' (head, e2e)" >&2; exit 2 ;;
esac
mkdir -p runs/finetune/stock
for frames in ${FRAMES:-20000 60000}; do for seed in ${SEEDS:-1 2 3}; do
  run=runs/finetune/stock/$RECIPE-$frames-s$seed
  [[ -e $run ]] && { echo "skip $run"; continue; }
  echo "$(date -u +%FT%TZ) start $run"
  $FOCALAD finetune --config "$config" --init "$init" --out "$run" \
    --set ppo.total_frames="$frames" --set ppo.seed="$seed" --set progress=false > "$run.log" 2>&1 \
    || echo "FAILED $run (see $run.log)"
  echo "$(date -u +%FT%TZ) end $run"
done; done
