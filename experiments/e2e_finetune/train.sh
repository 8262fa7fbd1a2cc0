#!/usr/bin/env bash
# Trains the study's runs, two at a time (PARALLEL=2; the box has 2 cores), in the foreground; start it with nohup.
#   bash experiments/e2e_finetune/train.sh RECIPE:SEED [RECIPE:SEED ...]
#   e.g. nohup bash experiments/e2e_finetune/train.sh scene:1 e2e:1 scene:2 e2e:2 > runs/e2e-queue.log 2>&1 &
# Recipes (each from pretrained/focalad-highway unless said):
#   head       (a) the shipped head recipe, configs/finetune_safe.yaml (hand features + lane-safety mask)
#   scene      (b) the head alone learns, reading only FocalAD's outputs (configs/finetune_scene.yaml)
#   e2e        (c) FocalAD itself learns too, same inputs and action space (configs/finetune_e2e.yaml)
#   sparse-e2e (e) recipe (c) from the no-ELAI twin pretrained/sparsedrive-highway
#   e2e-rear   recipe (c) with ELAI's scores also supervised with the car behind in each next lane, in pretraining
#              and in the imitation term (configs/finetune_e2e_rear.yaml from runs/pretrain/focalad-rear/checkpoints/last, made by
#              focalad-rl pretrain --config configs/pretrain_rear.yaml --out runs/pretrain/focalad-rear)
#   e2e-tokens recipe (c) with the head also reading ELAI's top-k agents one by one (configs/finetune_e2e_tokens.yaml)
#   scene-tokens recipe (b) with the same head: only the head learns (configs/finetune_scene_tokens.yaml)
#   e2e-motion recipe e2e-tokens with the head also reading the top-k agents' predicted motion
#              (configs/finetune_e2e_motion.yaml); scene-motion: its head-only twin (configs/finetune_scene_motion.yaml)
#   e2e-safe   (d) recipe (c) with the head recipe's hand features and lane-safety mask (configs/finetune_e2e_safe.yaml)
#   e2e-gaps   recipe e2e-motion with the head also reading a learned gap reading, regressed on the true gaps
#              (configs/finetune_e2e_gaps.yaml); scene-gaps: its head-only twin (configs/finetune_scene_gaps.yaml);
#              e2e-gaps-safe: e2e-gaps with the lane-safety rule reading the learned gaps (configs/finetune_e2e_gaps_safe.yaml)
#   e2e-query  recipe e2e-gaps whose gap reading attends over every agent, in its own gradient group
#              (configs/finetune_e2e_query.yaml); scene-query: its head-only twin (configs/finetune_scene_query.yaml)
#   e2e-query-step  e2e-query with the gap net at its own constant Adam step (configs/finetune_e2e_query_step.yaml);
#              scene-query-step: its head-only twin (configs/finetune_scene_query_step.yaml); sparse-query-step:
#              e2e-query-step from the no-ELAI twin pretrained/sparsedrive-highway
#   e2e-query-rule  e2e-query-step with the lane-safety rule as a training target, never executed
#              (configs/finetune_e2e_query_rule.yaml); scene-query-rule: its head-only twin
#              (configs/finetune_scene_query_rule.yaml); sparse-query-rule: from pretrained/sparsedrive-highway
#   e2e-query-rule-bc  e2e-query-rule with the planner's step 3x lower and the imitation term 3x heavier
#              (configs/finetune_e2e_query_rule_bc.yaml)
#   e2e-query-rule-anchor  e2e-query-rule with the anchor scoring the head's mean shift at σ 0.3
#              (configs/finetune_e2e_query_rule_anchor.yaml)
#   e2e-query-rule-anchor-mid  the same at σ 0.6 (configs/finetune_e2e_query_rule_anchor_mid.yaml)
#   e2e-query-rule-anchor-calm  σ 0.3, the anchor on calm states only (no agent's criticality label above 0.3;
#              configs/finetune_e2e_query_rule_anchor_calm.yaml)
#   e2e-query-rule-anchor-calm-late  the same with the anchor on from half-way (51,200 frames;
#              configs/finetune_e2e_query_rule_anchor_calm_late.yaml)
#   e2e-query-rule-hindsight  e2e-query-rule with ELAI's scores also taught which agents came close in the
#              batch's own next 6 s (configs/finetune_e2e_query_rule_hindsight.yaml)
#   sb3-bc     (f) SB3 PPO warm-started by behaviour cloning on the same data, trained where (c) trains
#              (configs/sb3_bc.yaml; training envs seeded 100*SEED ...; the closed-loop scoring is left to the study)
# Each run writes runs/finetune/e2e-study/RECIPE-sSEED/ and RECIPE-sSEED.log; a run directory that already holds
# metrics.json (a finished run) is skipped.
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=runs/finetune/e2e-study
mkdir -p "$OUT"
one() {
  local recipe=${1%%:*} seed=${1##*:} config init=pretrained/focalad-highway
  case $recipe in
    head) config=configs/finetune_safe.yaml ;;
    scene) config=configs/finetune_scene.yaml ;;
    e2e) config=configs/finetune_e2e.yaml ;;
    sparse-e2e) config=configs/finetune_e2e.yaml; init=pretrained/sparsedrive-highway ;;
    e2e-tokens) config=configs/finetune_e2e_tokens.yaml ;;
    scene-tokens) config=configs/finetune_scene_tokens.yaml ;;
    e2e-safe) config=configs/finetune_e2e_safe.yaml ;;
    e2e-motion) config=configs/finetune_e2e_motion.yaml ;;
    scene-motion) config=configs/finetune_scene_motion.yaml ;;
    e2e-gaps) config=configs/finetune_e2e_gaps.yaml ;;
    scene-gaps) config=configs/finetune_scene_gaps.yaml ;;
    e2e-gaps-safe) config=configs/finetune_e2e_gaps_safe.yaml ;;
    e2e-query) config=configs/finetune_e2e_query.yaml ;;
    scene-query) config=configs/finetune_scene_query.yaml ;;
    e2e-query-step) config=configs/finetune_e2e_query_step.yaml ;;
    scene-query-step) config=configs/finetune_scene_query_step.yaml ;;
    sparse-query-step) config=configs/finetune_e2e_query_step.yaml; init=pretrained/sparsedrive-highway ;;
    e2e-query-rule) config=configs/finetune_e2e_query_rule.yaml ;;
    scene-query-rule) config=configs/finetune_scene_query_rule.yaml ;;
    sparse-query-rule) config=configs/finetune_e2e_query_rule.yaml; init=pretrained/sparsedrive-highway ;;
    e2e-query-rule-bc) config=configs/finetune_e2e_query_rule_bc.yaml ;;
    e2e-query-rule-anchor) config=configs/finetune_e2e_query_rule_anchor.yaml ;;
    e2e-query-rule-anchor-mid) config=configs/finetune_e2e_query_rule_anchor_mid.yaml ;;
    e2e-query-rule-anchor-calm) config=configs/finetune_e2e_query_rule_anchor_calm.yaml ;;
    e2e-query-rule-anchor-calm-late) config=configs/finetune_e2e_query_rule_anchor_calm_late.yaml ;;
    e2e-query-rule-hindsight) config=configs/finetune_e2e_query_rule_hindsight.yaml ;;
    e2e-rear) config=configs/finetune_e2e_rear.yaml; init=runs/pretrain/focalad-rear/checkpoints/last ;;
    sb3-bc) config=configs/sb3_bc.yaml ;;
    *) echo "unknown recipe '$recipe' ($(grep -oE '^    [a-z0-9-]+\)' "$SCRIPT" | tr -d ' )' | paste -sd, | sed 's/,/, /g'))" >&2
       return 2 ;;
  esac
  local run="$OUT/$recipe-s$seed"
  [[ -e $run/metrics.json ]] && { echo "skip $run (done)"; return 0; }
  echo "$(date -u +%FT%TZ) start $run"
  if [[ $recipe == sb3-bc ]]; then
    .venv/bin/focalad-rl baseline-sb3 --config "$config" --out "$run" --set seed=$((100 * seed)) \
      --set evaluate=false > "$run.log" 2>&1 || echo "FAILED $run (see $run.log)"
  else
    .venv/bin/focalad-rl finetune --config "$config" --init "$init" --out "$run" --set ppo.seed="$seed" \
      --set progress=false > "$run.log" 2>&1 || echo "FAILED $run (see $run.log)"
  fi
  echo "$(date -u +%FT%TZ) end $run"
}
export -f one
export OUT SCRIPT="$PWD/experiments/e2e_finetune/train.sh"  # the unknown-recipe message lists its case labels
printf '%s\n' "$@" | xargs -P "${PARALLEL:-2}" -I{} bash -c 'one {}'
