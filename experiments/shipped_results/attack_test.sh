#!/usr/bin/env bash
# Attack success on the TEST block's mining bases (650000-650009 per adversarial scenario; logged in
# docs/results/test_log.jsonl): the shipped planners against the training attacker (random search) and the held-out
# one (cem), at budgets 8 and 32, certified by the search-expert (it escapes by changing lane, so it rejects fewer
# fair draws than the lookahead expert). Outputs experiments/shipped_results/results/mined/test_<policy>_<attacker>_b<B>.json and the table
# docs/results/asr_test.md.
#   [BUDGETS="8 32"] bash experiments/shipped_results/attack_test.sh [POLICY ...]    (default: the two shipped planners, B = 8 and 32)
set -euo pipefail
cd "$(dirname "$0")/../.."
M=experiments/shipped_results/results/mined
for P in "${@:-pretrained/focalad-highway pretrained/focalad-highway-ppo}"; do
  for POLICY in $P; do
    for A in random cem; do
      for B in ${BUDGETS:-8 32}; do
        OUT=$M/test_$(basename "$POLICY")_${A}_b$B.json
        [[ -e $OUT ]] && continue
        echo "$(date -u +%FT%TZ) $OUT"
        .venv/bin/focalad-rl mine --policy "$POLICY" --scenarios adversarial --protocol test --budget $B \
          --attacker $A --set certificate=search-expert --workers 2 --out "$OUT" > "${OUT%.json}.txt"
      done
    done
  done
done
.venv/bin/python scripts/asr_table.py $M/test_*.json --out docs/results/asr_test.md > /dev/null
