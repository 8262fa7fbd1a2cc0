#!/usr/bin/env bash
# Regenerate the three shipped model cards from committed result files (no number typed by hand).
#   bash scripts/model_cards.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PY=.venv/bin/python
R=docs/results
DATA='focalad-rl collect --out data/highway-lapses --set nominal_train.episodes=1600 --set nominal_train.expert_lapse_rate=0.1 --set nominal_val.episodes=40 --set adversarial_val.episodes=60'
# the test block only (scripts/test_block.sh and the commands atop test_d1.0.md): played once, logged
CLOSED=(--closed-loop $R/test_d0.5.json.gz --closed-loop $R/test_d0.75.json.gz --closed-loop $R/test_d1.0.json.gz --closed-loop $R/test_d1.0_bounds.json.gz)
RECIPE="--set data=data/highway-lapses --set optim.epochs=4 --set model.lane_features=true --set model.plan_attention=true --set model.plan_modes=1 --set model.lane_prior=true --set threads=1 --set progress=false"
VERDICT="Closed loop (tables below; failure = any ending but the time limit): see experiments/planner_ablation/README.md for the 3-seed comparison with the no-ELAI baseline and experiments/leader_sensitivity/leader_sensitivity.jsonl for whether the plan responds to its leader. Changes from the paper's recipe, all measured in experiments/planner_that_drives/: each agent's relation to the ego lane (lateral offset, same-lane flag, gap, relative speed, inverse TTC) feeds the agent encoder and ELAI's edges (model.lane_features); the plan query cross-attends the ego and agent tokens (model.plan_attention); one plan mode (model.plan_modes=1: with six, the argmax mode was the wrong one behind a close leader); plans are residuals on a lane-following prior (model.lane_prior). Trained on nominal traffic only: the five adversarial types are held out."

$PY scripts/model_card.py pretrained/focalad-highway --title "FocalAD (ELAI + FLA, k = 5, leader-aware), highway" \
  --train $R/pretrain_focalad-highway.json --eval $R/open_loop_focalad-highway.json --data-dir data/highway-lapses \
  --train-command "focalad-rl pretrain --config configs/pretrain.yaml --out runs/pretrain/leader-C $RECIPE --set loss.score=1.0 --set loss.score_target=critical_or_leader" \
  --data-command "$DATA" "${CLOSED[@]}" \
  --notes "$VERDICT ELAI's interaction scores are supervised with the criticality labels plus the in-lane leader (loss.score=1, loss.score_target=critical_or_leader): without it ELAI had no signal to select the car the expert follows. Seed 0 of three (seed fixed before evaluation); the previous checkpoint's open-loop scores on the same data: experiments/planner_that_drives/open_loop_focalad-highway-previous.json."

$PY scripts/model_card.py pretrained/sparsedrive-highway --title "SparseDrive-style baseline (no ELAI, no FLA), highway" \
  --train $R/pretrain_sparsedrive-highway.json --eval $R/open_loop_sparsedrive-highway.json --data-dir data/highway-lapses \
  --train-command "focalad-rl pretrain --config configs/pretrain.yaml --out runs/pretrain/noelai-C $RECIPE --set model.use_elai=false --set loss.fla=0" \
  --data-command "$DATA" "${CLOSED[@]}" \
  --notes "$VERDICT The no-ELAI/no-FLA baseline from the same code (model.use_elai=false, loss.fla=0, no score supervision: it has no scores), same data, seed and recipe as pretrained/focalad-highway."

F=experiments/finetune_recipes/results
$PY scripts/model_card.py pretrained/focalad-highway-ppo --title "FocalAD fine-tuned with PPO (torchrl) over the executed plan, highway adversarial mixture" \
  --train $F/run_shipped.json --eval $R/open_loop_focalad-highway-ppo.json --data-dir data/highway-lapses \
  --train-command "focalad-rl finetune --config configs/finetune_safe.yaml --init pretrained/focalad-highway --out runs/finetune/safe-s0 --set ppo.seed=0 --set progress=false" \
  --data-command "$DATA (open-loop scoring, and the anchor's nominal-train states)" "${CLOSED[@]}" \
  --notes "Seed 0 (fixed before evaluation) of the head recipe configs/finetune_safe.yaml, trained with the command above. An earlier run of the same command and seed (safe-s0 in experiments/finetune_recipes/README.md) was not reproduced bit for bit on another machine (training is not bitwise repeatable across machines; evaluation is), so this checkpoint is another run of the recipe (safe9-s0 there; seeds 1 and 2 were trained again beside it). pretrained/focalad-highway frozen; PPO trains a head that, every 0.5 s, adds an acceleration (m/s², in [-12, 3]) to the plan the tracker executes and chooses keep / left / right lane (a one-lane shift blended in over 2 s). A lane gets no probability where the map lacks it, where it ends more than 10 m sooner than the ego's own (an on-ramp), or where its nearest car behind is closer than 5 m plus 2 s of its closing speed or its car ahead closer than 5 m plus 1 s (the lane-safety rule, applied in training as at evaluation). The head reads the ELAI features, the plan, the gaps ahead and behind in the ego's and the next lanes, whether the next-lane cars drift into the ego lane, and how far each lane goes ahead; a critic on the ELAI features. 102,400 env decisions on the adversarial mixture at difficulty 1.0 (scenario weights cut-in 2, merge 2, sudden-brake 1, blind-spot 2, tailgate 2; adversarial share 0.1 → 0.9), half of the adversarial episodes replaying adversaries mined against the policy being trained (refreshed every 2 batches), and an anchor (KL to the pretrained head, weight 0.5) on nominal-train states. Evaluation executes the deterministic policy (argmax lane after the masks, the head's mean acceleration); the weights file holds the backbone, the head (refinement.*) and the value head (value_head.*). Before/after on every seed, the mined held-out set, the attack success rate and SB3 at equal frames: experiments/finetune_recipes/README.md. Open loop scores the executed plan (refined, moved to the argmax lane) against the expert's future. 'epochs' counts PPO iterations, 'steps' and 'train samples' count env decisions."
