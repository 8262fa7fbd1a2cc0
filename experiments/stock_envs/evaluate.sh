#!/usr/bin/env bash
# The SB3 anchors (train_anchors.sh) and our fine-tuned planners (finetune.sh) beside the shipped planner on the
# same 100 test-block episodes of each stock id as zero_shot.sh (seeds 800000..800099, logged). The shipped
# planner's rows repeat zero_shot.sh's bit for bit (evaluation is deterministic): a check, and the paired "before".
#   BUDGET=20000 experiments/stock_envs/evaluate.sh [stock id ...]   (default: highway-fast-v0 highway-v0 merge-v0)
# BUDGET: the frames of the runs played (20000 or 60000), each budget its own file, as its runs finish.
# RECIPES: which runs (default "sb3 head": the anchors and the head recipe; "e2e": the end-to-end recipe's runs,
# into anchors_<id>_<BUDGET>_e2e.*).
# Writes experiments/stock_envs/results/anchors_<id>_<BUDGET>[_e2e].json.gz and .md.
set -euo pipefail
cd "$(dirname "$0")/../.."
FOCALAD=${FOCALAD:-.venv/bin/focalad-rl}
OUT=experiments/stock_envs/results
mkdir -p "$OUT"
RECIPES=${RECIPES:-sb3 head}
TAG=$([[ $RECIPES == e2e ]] && echo _e2e || true)
rows=()
for steps in ${BUDGET:?set BUDGET=20000 or 60000}; do for seed in 1 2 3; do
  for recipe in $RECIPES; do
    case $recipe in
      sb3) for algo in dqn ppo; do
             run=runs/stock/$algo-$steps-s$seed
             [[ -e $run/metrics.json ]] && rows+=("sb3-$algo-$steps-s$seed=$run")
           done ;;
      head) ft=runs/finetune/stock/head-$steps-s$seed
            [[ -e $ft/metrics.json ]] && rows+=("finetuned-$steps-s$seed=$ft/checkpoints/last") ;;
      e2e) ft=runs/finetune/stock/e2e-$steps-s$seed
           [[ -e $ft/metrics.json ]] && rows+=("finetuned-e2e-$steps-s$seed=$ft/checkpoints/last") ;;
    esac
  done
done; done
echo "policies: ${rows[*]}"
for id in ${@:-highway-fast-v0 highway-v0 merge-v0}; do
  case $id in highway-v0) dur=40 ;; *) dur=30 ;; esac
  run=runs/evaluate/stock-anchors-$id-$BUDGET$TAG
  $FOCALAD evaluate --checkpoint pretrained/focalad-highway-ppo --closed-loop "stock:$id" --protocol test \
    --episodes "${EPISODES:-100}" --workers "${WORKERS:-1}" --set closed_loop.duration=$dur \
    --baselines "${rows[@]}" --out "$run" > "$OUT/anchors_${id}_$BUDGET$TAG.md"
  gzip -c "$run/metrics.json" > "$OUT/anchors_${id}_$BUDGET$TAG.json.gz"
done
