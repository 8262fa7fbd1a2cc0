#!/usr/bin/env bash
# Zero-shot on highway-env's own environments: the shipped planners and the references on 100 test-block
# episodes of each stock id (seeds 800000..800099, logged to docs/results/test_log.jsonl).
#   experiments/stock_envs/zero_shot.sh [stock id ...]      (default: highway-fast-v0 merge-v0 highway-v0)
# Writes experiments/stock_envs/results/zero_shot_<id>.json.gz and .md. Episode length: the stock one
# (highway-v0 40 s, highway-fast-v0 30 s); merge-v0 has none, 30 s is set (its merge ends the episode at ~20 s).
set -euo pipefail
cd "$(dirname "$0")/../.."
FOCALAD=${FOCALAD:-.venv/bin/focalad-rl}
OUT=experiments/stock_envs/results
mkdir -p "$OUT"
for id in "${@:-highway-fast-v0 merge-v0 highway-v0}"; do
  for one in $id; do
    case $one in highway-v0) dur=40 ;; *) dur=30 ;; esac
    run=runs/evaluate/zero-shot-$one
    $FOCALAD evaluate --checkpoint pretrained/focalad-highway --closed-loop "stock:$one" --protocol test \
      --episodes "${EPISODES:-100}" --workers "${WORKERS:-1}" --set closed_loop.duration=$dur \
      --baselines pretrained/focalad-highway-ppo idm-planner idm-mobil-planner lookahead-expert constant-velocity \
      --out "$run" > "$OUT/zero_shot_$one.md"
    gzip -c "$run/metrics.json" > "$OUT/zero_shot_$one.json.gz"
  done
done
