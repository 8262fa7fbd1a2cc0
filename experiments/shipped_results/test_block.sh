#!/usr/bin/env bash
# The test block (closed-loop seeds 800000+, 100 episodes per scenario, nominal + adversarial), played once per
# shipped checkpoint and reference and logged in docs/results/test_log.jsonl: docs/results/test_d{0.5,0.75}.*
# (the shipped planners beside every reference) and test_d1.0_bounds.* (the no-ELAI twin, the lookahead expert and
# the search-expert bound at 1.0, beside test_d1.0.*, which holds the rest at 1.0).
#   bash experiments/shipped_results/test_block.sh [0.5] [0.75] [bounds]     (default: all three; ~15-25 min each on 2 idle cores)
set -euo pipefail
cd "$(dirname "$0")/../.."
R=docs/results
PAIRS="focalad-highway:focalad-highway-ppo focalad-highway-ppo:escape-rule focalad-highway-ppo:idm-mobil-planner focalad-highway-ppo:lookahead-expert focalad-highway:sparsedrive-highway"
for WHAT in "${@:-0.5 0.75 bounds}"; do
  for W in $WHAT; do
    if [[ $W == bounds ]]; then
      D=1.0; NAME=test_d1.0_bounds
      POLICIES="--checkpoint pretrained/sparsedrive-highway --baselines lookahead-expert search-expert"
      TITLE="Test block, difficulty 1.0: the no-ELAI twin, the lookahead expert and the search-expert bound"
      P="sparsedrive-highway:search-expert lookahead-expert:search-expert"
    else
      D=$W; NAME=test_d$D
      POLICIES="--checkpoint pretrained/focalad-highway --baselines pretrained/focalad-highway-ppo pretrained/sparsedrive-highway escape-rule idm-mobil-planner idm-planner lookahead-expert"
      TITLE="Test block, difficulty $D: the shipped planners beside the references"
      P=$PAIRS
    fi
    EVAL="focalad-rl evaluate $POLICIES --closed-loop nominal adversarial --protocol test --episodes 100 --workers 2 --set closed_loop.difficulty=$D --out runs/evaluate/$NAME"
    COPY="gzip -c runs/evaluate/$NAME/metrics.json > $R/$NAME.json.gz"
    TABLE="python scripts/finetune_results.py $R/$NAME.json.gz --out $R/$NAME.md --title '$TITLE' --paired $P"
    echo "$(date -u +%FT%TZ) $NAME"
    .venv/bin/$EVAL > /dev/null
    eval "$COPY"
    eval ".venv/bin/$TABLE --commands \"\$EVAL\" \"\$COPY\" \"\$TABLE\"" > /dev/null
  done
done
