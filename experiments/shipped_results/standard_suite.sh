#!/usr/bin/env bash
# The standard closed-loop suite of the shipped and reference planners (experiments/shipped_results/results/closed_loop_d{0.5,1.0}.*).
#   bash experiments/shipped_results/standard_suite.sh        (about 4 minutes per difficulty on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/../.."
for D in 0.5 1.0; do
  EVAL="focalad-rl evaluate --checkpoint pretrained/focalad-highway --closed-loop nominal adversarial --baselines lookahead-expert idm-planner constant-velocity expert pretrained/sparsedrive-highway pretrained/focalad-highway-ppo --episodes 40 --workers 2 --set closed_loop.difficulty=$D --out runs/evaluate/closed_loop_d$D"
  COPY="cp runs/evaluate/closed_loop_d$D/metrics.json experiments/shipped_results/results/closed_loop_d$D.json"
  TABLE="python scripts/finetune_results.py experiments/shipped_results/results/closed_loop_d$D.json --out experiments/shipped_results/results/closed_loop_d$D.md --title 'Closed loop at difficulty $D: shipped planners and reference planners' --paired focalad-highway:focalad-highway-ppo focalad-highway:sparsedrive-highway focalad-highway:constant-velocity focalad-highway:idm-planner"
  .venv/bin/$EVAL > /dev/null
  $COPY
  eval ".venv/bin/$TABLE --commands \"\$EVAL\" \"\$COPY\" \"\$TABLE\"" > /dev/null
done
