#!/usr/bin/env bash
# Regenerate the three shipped model cards from committed result files (no number typed by hand).
#   bash scripts/model_cards.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PY=.venv/bin/python
R=docs/results
DATA='focalad-rl collect --out data/highway-lapses --set nominal_train.episodes=1600 --set nominal_train.expert_lapse_rate=0.1 --set nominal_val.episodes=40 --set adversarial_val.episodes=60'
CLOSED=(--closed-loop $R/closed_loop_d0.5.json --closed-loop $R/closed_loop_d1.0.json)
VERDICT="Closed loop (tables below; tracker fixed, failure = any ending but the time limit) this planner is **not a driver yet**: at difficulty 0.5 it fails about as often as constant velocity, far more than the rule-based idm-planner, which reads the same observation, and the lookahead expert shows every episode is solvable through the same waypoint interface. Why the plan ignores its leader and picks the wrong mode is measured in issue #13 and in docs/results/superseded-2026-12-15/copycat.md (numbers there predate the tracker fix)."

$PY scripts/model_card.py pretrained/focalad-highway --title "FocalAD (ELAI + FLA, k = 5), highway" \
  --train $R/pretrain_focalad-highway.json --eval $R/open_loop_focalad-highway.json --data-dir data/highway-lapses \
  --train-command "focalad-rl pretrain --out runs/pretrain/focalad-s0 --set data=data/highway-lapses --set optim.epochs=8 --set model.ego_history=false --set threads=1" \
  --data-command "$DATA" "${CLOSED[@]}" \
  --notes "$VERDICT Trained with model.ego_history=false on data with DART-style expert lapses (expert_lapse_rate=0.1). This checkpoint is the *before* of PPO fine-tuning (pretrained/focalad-highway-ppo)."

$PY scripts/model_card.py pretrained/sparsedrive-highway --title "SparseDrive-style baseline (no ELAI, no FLA), highway" \
  --train $R/pretrain_sparsedrive-highway.json --eval $R/open_loop_sparsedrive-highway.json --data-dir data/highway-lapses \
  --train-command "focalad-rl pretrain --out runs/pretrain/sparsedrive-s0 --set data=data/highway-lapses --set optim.epochs=8 --set model.ego_history=false --set model.use_elai=false --set loss.fla=0 --set threads=1" \
  --data-command "$DATA" "${CLOSED[@]}" \
  --notes "$VERDICT The no-ELAI/no-FLA baseline from the same code (model.use_elai=false, loss.fla=0), same data, seed and recipe as pretrained/focalad-highway; one seed each, so the FocalAD-vs-baseline difference in the tables is not a result (the closed-loop ablation over 3 seeds is issue #13)."

$PY scripts/model_card.py pretrained/focalad-highway-ppo --title "FocalAD fine-tuned with PPO (torchrl), highway adversarial mixture" \
  --train $R/superseded-2026-12-15/finetune_run_s0.json --eval $R/open_loop_focalad-highway-ppo.json --data-dir data/highway-lapses \
  --train-command "focalad-rl finetune --config configs/finetune.yaml --init pretrained/focalad-highway --out runs/finetune/lapse-s0 --set ppo.seed=0 --set data=data/highway-lapses --set progress=false" \
  --data-command "$DATA (the imitation term's expert batches)" "${CLOSED[@]}" \
  --notes "$VERDICT Fine-tuned with 20,480 env steps of the old PPO recipe, under the old (biased) tracker; against pretrained/focalad-highway on the same episodes it changes nothing significant (docs/results/closed_loop_d0.5.md). PPO that changes behaviour is issue #15. The weights file also holds the PPO heads (actor_critic.*: the plan σ and the value head) so focalad-rl finetune --init of this directory continues with them; evaluation ignores them. 'epochs' counts PPO iterations, 'steps' and 'train samples' count env decisions."
