#!/usr/bin/env bash
# The SB3 anchors highway-env users train: DQN and PPO on stock highway-fast-v0 with highway-env's documented
# settings (configs/stock_dqn.yaml, configs/stock_ppo.yaml), at their budget (2e4 steps) and 3x it, 3 seeds.
#   nohup experiments/stock_envs/train_anchors.sh > runs/stock-anchors.log 2>&1 &
# Writes runs/stock/<algo>-<steps>-s<seed>/ (a run holding metrics.json is skipped); PARALLEL=1 by default.
set -euo pipefail
cd "$(dirname "$0")/../.."
FOCALAD=${FOCALAD:-.venv/bin/focalad-rl}
one() {
  local algo=$1 steps=$2 seed=$3 run=runs/stock/$1-$2-s$3
  [[ -e $run/metrics.json ]] && { echo "skip $run"; return 0; }
  echo "$(date -u +%FT%TZ) start $run"
  $FOCALAD baseline-stock --config "configs/stock_$algo.yaml" --set total_steps="$steps" --set seed=$((100 * seed)) \
    --out "$run" > "$run.log" 2>&1 || echo "FAILED $run (see $run.log)"
  echo "$(date -u +%FT%TZ) end $run"
}
export -f one
export FOCALAD
mkdir -p runs/stock
for steps in ${STEPS:-20000 60000}; do for seed in ${SEEDS:-1 2 3}; do for algo in dqn ppo; do
  echo "$algo $steps $seed"; done; done; done | xargs -P "${PARALLEL:-1}" -L 1 bash -c 'one "$@"' _
