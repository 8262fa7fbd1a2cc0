#!/usr/bin/env bash
# Scores policies closed loop (nominal + adversarial) at difficulty D beside the pretrained planner (or CHECKPOINT),
# on the VALIDATION block (closed-loop seeds 500000+), or on the TEST block (800000+, each run logged in
# docs/results/test_log.jsonl) with PROTOCOL=test. Writes experiments/e2e_finetune/results/[test_]NAME_dD.{txt,json.gz}.
#   [PROTOCOL=test] [CHECKPOINT=C] bash experiments/e2e_finetune/evaluate.sh D EPISODES NAME [POLICY...]
# e.g. bash experiments/e2e_finetune/evaluate.sh 1.0 40 refs scene-s0=runs/finetune/e2e-study/scene-s0/checkpoints/last \
#        pretrained/focalad-highway-ppo escape-rule idm-mobil-planner
set -euo pipefail
cd "$(dirname "$0")/../.."
D=$1; N=$2; NAME=$3; shift 3
PROTOCOL=${PROTOCOL:-validation}
CHECKPOINT=${CHECKPOINT:-pretrained/focalad-highway}
PREFIX=$([[ $PROTOCOL == test ]] && echo test_ || true)
OUT=experiments/e2e_finetune/results
RUN=runs/evaluate/e2e-study-$PREFIX$NAME-d$D
mkdir -p "$OUT"
.venv/bin/focalad-rl evaluate --checkpoint "$CHECKPOINT" --closed-loop nominal adversarial --protocol "$PROTOCOL" \
  --episodes "$N" --workers 2 --set closed_loop.difficulty="$D" ${1:+--baselines "$@"} --out "$RUN" \
  > "$OUT/$PREFIX${NAME}_d$D.txt"
gzip -c "$RUN/metrics.json" > "$OUT/$PREFIX${NAME}_d$D.json.gz"
