#!/usr/bin/env bash
# Everything measured for a newly shipped pretrained/focalad-highway-ppo beyond the standard suite:
#   cp runs/finetune/issue15/T-s0/checkpoints/last/{model.safetensors,config.json} pretrained/focalad-highway-ppo/
#   bash experiments/shipped_results/standard_suite.sh && bash experiments/finetune_recipes/ship_eval.sh        (about 8 + 10 minutes on 2 cores)
# Its training summary; its open loop, and what its head does on the validation splits; its adaptive attack success
# (B = 8) and the attack table; its deterministic against its stochastic policy at d 1.0; the replay of the set
# mined against the pretrained planner; the held-out mined set; and tables that put the shipped checkpoint beside
# the safe recipe's three seeds, the pool recipe and SB3 on the same episodes (experiments/finetune_recipes/results/shipped_*).
# The tables merge files by policy name, so the episode records of the policy both files hold (the pretrained
# planner) are compared first (shipped_reproducibility.txt).
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=.venv/bin/python
CLI=.venv/bin/focalad-rl
R=docs/results
F=experiments/finetune_recipes/results
P=pretrained/focalad-highway-ppo
PAIRED=(focalad-highway:focalad-highway-ppo pool-s0:focalad-highway-ppo safe-s0:focalad-highway-ppo
        focalad-highway-ppo:sb3-discrete focalad-highway-ppo:sb3-trajectory)
TITLE="the shipped checkpoint (the safe recipe, seed 0, retrained) beside the safe and pool recipes' seeds and SB3"
COMMAND="bash experiments/finetune_recipes/ship_eval.sh"
RUN=${RUN:-runs/finetune/issue15/T-s0}  # the training run the checkpoint was copied from

cp $RUN/metrics.json $F/run_shipped.json
$PY experiments/finetune_recipes/finetune_runs.py shipped=$RUN --out $F/shipped_training.md > /dev/null

$CLI evaluate --checkpoint $P --data data/highway-lapses --open-loop adversarial-val nominal-val --set threads=1 \
  --out runs/evaluate/open_loop_focalad-highway-ppo > $R/open_loop_focalad-highway-ppo.txt
cp runs/evaluate/open_loop_focalad-highway-ppo/metrics.json $R/open_loop_focalad-highway-ppo.json
for SPLIT in nominal-val adversarial-val; do  # why open loop moves: the head's acceleration and lane choice per scene
  $PY experiments/finetune_recipes/refinement_stats.py shipped=$P --split $SPLIT --out $F/shipped_refinement_${SPLIT/-/_}.json > /dev/null
done

$CLI mine --policy $P --scenarios adversarial --base-seeds 600000:600010 --budget 8 --workers 2 \
  --out $R/mined/focalad-highway-ppo_b8.json --name asr-focalad-highway-ppo > $R/mined/focalad-highway-ppo_b8.txt
$PY scripts/asr_table.py $R/mined/{expert,lookahead-expert,idm-planner,constant-velocity,focalad-highway,sparsedrive-highway,focalad-highway-ppo,sb3-discrete,sb3-trajectory}_b8.json \
  --out $R/asr_b8.md > /dev/null

$CLI evaluate --checkpoint pretrained/focalad-highway --closed-loop $R/mined/focalad-highway_b8.json \
  --baselines lookahead-expert expert idm-planner constant-velocity $P --workers 2 \
  --out runs/evaluate/replay_focalad-highway_b8 > $R/replay_focalad-highway_b8.txt
cp runs/evaluate/replay_focalad-highway_b8/metrics.json $R/replay_focalad-highway_b8.json

$CLI evaluate --checkpoint pretrained/focalad-highway --closed-loop $F/mined/focalad-highway_heldout40_b8.json \
  --baselines $P --workers 2 --out runs/evaluate/shipped_mined > /dev/null
cp runs/evaluate/shipped_mined/metrics.json $F/shipped_mined_heldout40.json

STOCHASTIC="python experiments/finetune_recipes/stochastic_eval.py $P --difficulty 1.0 --episodes 40 --out $F/stochastic_d1.0.json"
.venv/bin/$STOCHASTIC > /dev/null
$PY scripts/finetune_results.py $F/stochastic_d1.0.json --out $F/stochastic_d1.0.md --paired deterministic:stochastic \
  --title "Shipped focalad-highway-ppo: deterministic (executed) vs stochastic (collected with) policy, difficulty 1.0" \
  --commands "$STOCHASTIC" > /dev/null

{
  for D in 1.0 0.5; do
    echo "# d $D: $R/closed_loop_d$D.json against $F/safe_d$D.json"
    $PY scripts/compare_records.py $F/safe_d$D.json $R/closed_loop_d$D.json focalad-highway:focalad-highway
  done
  echo "# mined held-out set: $F/shipped_mined_heldout40.json against $F/safe_mined_heldout40.json"
  $PY scripts/compare_records.py $F/safe_mined_heldout40.json $F/shipped_mined_heldout40.json \
    focalad-highway:focalad-highway
} > $F/shipped_reproducibility.txt

for D in 1.0 0.5; do
  $PY scripts/finetune_results.py $F/safe_d$D.json $R/closed_loop_d$D.json --out $F/shipped_d$D.md \
    --title "Closed loop at difficulty $D: $TITLE" --paired "${PAIRED[@]}" \
    --commands "bash experiments/shipped_results/standard_suite.sh" "$COMMAND" > /dev/null
done
$PY scripts/finetune_results.py $F/safe_mined_heldout40.json $F/shipped_mined_heldout40.json \
  --out $F/shipped_mined_heldout40.md --title "The held-out mined set (mined against the pretrained planner): $TITLE" \
  --paired "${PAIRED[@]}" --commands "$COMMAND" > /dev/null
