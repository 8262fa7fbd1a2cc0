#!/usr/bin/env bash
# The shipped planners and the references under the two shifts that break the shipped head on validation
# (detection noise, denser traffic), unshifted on the same seeds beside them, on the TEST block (100 episodes per
# adversarial type, difficulty 1.0; logged in docs/results/test_log.jsonl):
# docs/results/shift_test_d1.0.{md,json.gz}. The last table is the summary: failure per shift, unshifted, ratio.
#   nohup bash experiments/shipped_results/shift_test.sh > runs/shift_test.log 2>&1 &   (about 15 min on 2 idle cores; the
# lookahead-expert, 10x slower per episode, is in the validation-block shift table only)
set -euo pipefail
cd "$(dirname "$0")/../.."
RUN=runs/evaluate/shift_test_d1.0
${NICE:-} .venv/bin/focalad-rl evaluate --checkpoint pretrained/focalad-highway-ppo --closed-loop shift:noise shift:dense \
  --protocol test --episodes 100 --workers "${WORKERS:-2}" --set closed_loop.difficulty=1.0 \
  --baselines pretrained/focalad-highway escape-rule idm-mobil-planner idm-planner --out "$RUN" \
  > docs/results/shift_test_d1.0.md
gzip -c "$RUN/metrics.json" > docs/results/shift_test_d1.0.json.gz
