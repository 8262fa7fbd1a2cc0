#!/usr/bin/env bash
# The shipped fine-tuned planner beside the references under every shifted condition (detection noise, denser
# traffic, 3 / 5 lanes, ego speed 20 / 32 m/s) and unshifted, on the same VALIDATION seeds (40 episodes per
# adversarial type, difficulty 1.0): experiments/shipped_results/results/shift_d1.0.{txt,json.gz}. The last table of the .txt is the
# summary: each policy's failure per shift, its unshifted failure and their ratio.
#   bash experiments/shipped_results/shift_suite.sh        (about 20 minutes on 2 idle cores)
set -euo pipefail
cd "$(dirname "$0")/../.."
.venv/bin/focalad-rl evaluate --checkpoint pretrained/focalad-highway-ppo --closed-loop shift --protocol validation \
  --episodes 40 --workers 2 --set closed_loop.difficulty=1.0 \
  --baselines escape-rule idm-mobil-planner idm-planner lookahead-expert --out runs/evaluate/shift_d1.0 \
  > experiments/shipped_results/results/shift_d1.0.txt
gzip -c runs/evaluate/shift_d1.0/metrics.json > experiments/shipped_results/results/shift_d1.0.json.gz
# the pretrained planner under the same shifts (its own file: the run above predates it)
.venv/bin/focalad-rl evaluate --checkpoint pretrained/focalad-highway --closed-loop shift --protocol validation \
  --episodes 40 --workers "${WORKERS:-2}" --set closed_loop.difficulty=1.0 --out runs/evaluate/shift_pretrained_d1.0 \
  > experiments/shipped_results/results/shift_pretrained_d1.0.txt
gzip -c runs/evaluate/shift_pretrained_d1.0/metrics.json > experiments/shipped_results/results/shift_pretrained_d1.0.json.gz
