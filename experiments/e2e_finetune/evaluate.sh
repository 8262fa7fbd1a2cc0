#!/usr/bin/env bash
# Scores policies on the VALIDATION block (closed-loop seeds 500000+, nominal + adversarial) beside the pretrained
# planner, at difficulty D; writes experiments/e2e_finetune/results/NAME_dD.{txt,json}.
#   bash experiments/e2e_finetune/evaluate.sh D EPISODES NAME POLICY...
# e.g. bash experiments/e2e_finetune/evaluate.sh 1.0 40 refs scene-s0=runs/finetune/e2e-study/scene-s0/checkpoints/last \
#        pretrained/focalad-highway-ppo escape-rule idm-mobil-planner
set -euo pipefail
cd "$(dirname "$0")/../.."
D=$1; N=$2; NAME=$3; shift 3
OUT=experiments/e2e_finetune/results
mkdir -p "$OUT"
.venv/bin/focalad-rl evaluate --checkpoint pretrained/focalad-highway --closed-loop nominal adversarial \
  --protocol validation --episodes "$N" --workers 2 --set closed_loop.difficulty="$D" --baselines "$@" \
  --out "runs/evaluate/e2e-study-$NAME-d$D" > "$OUT/${NAME}_d$D.txt"
cp "runs/evaluate/e2e-study-$NAME-d$D/metrics.json" "$OUT/${NAME}_d$D.json"
