#!/usr/bin/env bash
# Plays each study run's last checkpoint on the TEST block (100 episodes per scenario, nominal + adversarial) at
# difficulty 1.0 and 0.5, once, as soon as its training has finished (metrics.json written); each play is logged
# in docs/results/test_log.jsonl. The checkpoint rule (the last one) was fixed before any run: nothing is chosen here.
#   nohup bash experiments/e2e_finetune/evaluate_runs.sh scene-s1 e2e-s1 ... > runs/e2e-eval.log 2>&1 &
set -euo pipefail
cd "$(dirname "$0")/../.."
STUDY=runs/finetune/e2e-study
mkdir -p "$STUDY/named"
for R in "$@"; do
  until [[ -e $STUDY/$R/metrics.json ]]; do sleep 30; done
  ln -sfn "../$R/checkpoints/last" "$STUDY/named/$R"  # the directory's name is the policy's row name
  for D in 1.0 0.5; do
    [[ -e experiments/e2e_finetune/results/test_${R}_d$D.json.gz ]] && continue
    echo "$(date -u +%FT%TZ) test $R d$D"
    PROTOCOL=test CHECKPOINT="$STUDY/named/$R" bash experiments/e2e_finetune/evaluate.sh "$D" 100 "$R"
  done
done
echo "$(date -u +%FT%TZ) done"
