#!/usr/bin/env bash
# Trains the recipes of the end-to-end study, seed S (default 0), side by side, in the background.
#   bash experiments/e2e_finetune/train.sh [SEED]
# (b) scene: the head alone learns, reading only FocalAD's outputs (configs/finetune_scene.yaml)
# (c) e2e:   FocalAD itself learns too, same inputs and action space (configs/finetune_e2e.yaml)
set -euo pipefail
cd "$(dirname "$0")/../.."
SEED=${1:-0}
OUT=runs/finetune/e2e-study
mkdir -p "$OUT"
for R in scene e2e; do
  nohup .venv/bin/focalad-rl finetune --config configs/finetune_$R.yaml --init pretrained/focalad-highway \
    --out "$OUT/$R-s$SEED" --set ppo.seed="$SEED" --set progress=false > "$OUT/$R-s$SEED.log" 2>&1 &
done
