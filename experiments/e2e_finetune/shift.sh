#!/usr/bin/env bash
# The shipped head recipe (a) and the end-to-end runs (c) under detection noise and denser traffic, beside the
# unshifted adversarial suite on the same seeds, on the VALIDATION block (40 episodes per scenario, difficulty 1.0):
# does the planner that reads no hand-built readings degrade less? -> results/shift_d1.0.{txt,json.gz}
#   bash experiments/e2e_finetune/shift.sh                       # (a), (c) s1-s3, escape-rule, idm-planner
#   NAME=tokens bash experiments/e2e_finetune/shift.sh e2e-tokens-s1 e2e-tokens-s2 e2e-tokens-s3
#                                                                # (a) and those runs -> results/shift_tokens_d1.0.*
set -euo pipefail
cd "$(dirname "$0")/../.."
S=runs/finetune/e2e-study/named
R=experiments/e2e_finetune/results
OUT=shift${NAME:+_$NAME}_d1.0
if (( $# )); then POLICIES=$(printf "$S/%s " "$@"); else POLICIES="$S/e2e-s1 $S/e2e-s2 $S/e2e-s3 escape-rule idm-planner"; fi
.venv/bin/focalad-rl evaluate --checkpoint pretrained/focalad-highway-ppo --closed-loop shift:noise shift:dense \
  --protocol validation --episodes 40 --workers 2 --set closed_loop.difficulty=1.0 \
  --baselines $POLICIES --out runs/evaluate/e2e-study-$OUT > $R/$OUT.txt
gzip -c runs/evaluate/e2e-study-$OUT/metrics.json > $R/$OUT.json.gz
