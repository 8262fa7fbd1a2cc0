#!/usr/bin/env bash
# Exploratory (experiments/finetune_recipes/README.md, "Open loop" under "Not done"): the pooled recipe with the anchor at 1.0.
#   bash experiments/finetune_recipes/exploratory_anchor1.sh        (about 10 minutes on 2 cores, after the three training runs)
# Training, three seeds side by side (~1,300 s each):
#   focalad-rl finetune --config configs/finetune_lane_anchor_pool.yaml --init pretrained/focalad-highway \
#     --out runs/finetune/issue15/F-sS --set ppo.seed=S --set ppo.anchor_coeff=1.0 --set progress=false
# Needs the pool runs E-s0..2 too (the paired rows). Writes experiments/finetune_recipes/results/exploratory_anchor1_*,
# mined/exploratory_anchor1-s*_b8.* and run_exploratory_anchor1-s*.json.
set -euo pipefail
cd "$(dirname "$0")/../.."
CLI=.venv/bin/focalad-rl
R=runs/finetune/issue15
OUT=experiments/finetune_recipes/results
for D in 1.0 0.5; do
  $CLI evaluate --checkpoint pretrained/focalad-highway --closed-loop nominal adversarial \
    --baselines pool-s0=$R/E-s0/checkpoints/last pool-s1=$R/E-s1/checkpoints/last pool-s2=$R/E-s2/checkpoints/last \
    a1-s0=$R/F-s0/checkpoints/last a1-s1=$R/F-s1/checkpoints/last a1-s2=$R/F-s2/checkpoints/last \
    --episodes 40 --workers 2 --set closed_loop.difficulty=$D --out runs/evaluate/issue15_a1_d$D > /dev/null
  cp runs/evaluate/issue15_a1_d$D/metrics.json $OUT/exploratory_anchor1_d$D.json
  .venv/bin/python scripts/finetune_results.py $OUT/exploratory_anchor1_d$D.json --out $OUT/exploratory_anchor1_d$D.md \
    --title "Exploratory: the pooled recipe with anchor_coeff 1.0 (a1) vs 0.5 (pool, shipped recipe), closed loop at difficulty $D" \
    --paired focalad-highway:a1-s0 focalad-highway:a1-s1 focalad-highway:a1-s2 pool-s0:a1-s0 pool-s1:a1-s1 pool-s2:a1-s2 \
    --commands "bash experiments/finetune_recipes/exploratory_anchor1.sh" > /dev/null
done
for S in 0 1 2; do
  $CLI mine --policy a1-s$S=$R/F-s$S/checkpoints/last --scenarios adversarial --base-seeds 600000:600010 \
    --budget 8 --workers 2 --out $OUT/mined/exploratory_anchor1-s${S}_b8.json --name asr-a1-s$S \
    > $OUT/mined/exploratory_anchor1-s${S}_b8.txt
  $CLI evaluate --checkpoint $R/F-s$S/checkpoints/last --open-loop nominal-val adversarial-val \
    --data data/highway-lapses --set threads=1 --out runs/evaluate/issue15_ol_a1-s$S > /dev/null
  cp runs/evaluate/issue15_ol_a1-s$S/metrics.json $OUT/exploratory_anchor1_open_loop-s$S.json
  cp $R/F-s$S/metrics.json $OUT/run_exploratory_anchor1-s$S.json
done
