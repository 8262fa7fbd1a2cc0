#!/usr/bin/env bash
# Sets mined against the PPO-free references on the TEST bases (attack_test.sh: B = 32, random and cem, each
# failure certified by the search-expert), replayed by the shipped planners, the references and the search-expert
# itself (logged in docs/results/test_log.jsonl):
# experiments/shipped_results/results/replay_test_<reference>_<attacker>_b32.{txt,json.gz}; table: docs/results/replay_test.md.
#   bash experiments/shipped_results/replay_test.sh [REFERENCE ...]    (default: escape-rule idm-mobil-planner)
set -euo pipefail
cd "$(dirname "$0")/../.."
R=experiments/shipped_results/results
for REF in "${@:-escape-rule idm-mobil-planner}"; do
  for P in $REF; do
    for A in random cem; do
      NAME=replay_test_${P}_${A}_b32
      [[ -e $R/$NAME.json.gz ]] && continue
      echo "$(date -u +%FT%TZ) $NAME"
      ${NICE:-} .venv/bin/focalad-rl evaluate --checkpoint pretrained/focalad-highway-ppo --protocol test \
        --closed-loop "$R/mined/test_${P}_${A}_b32.json" --workers "${WORKERS:-2}" \
        --baselines pretrained/focalad-highway escape-rule idm-mobil-planner idm-planner lookahead-expert search-expert \
        --out runs/evaluate/$NAME > "$R/$NAME.txt"
      gzip -c runs/evaluate/$NAME/metrics.json > "$R/$NAME.json.gz"
    done
  done
done
