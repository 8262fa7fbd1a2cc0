#!/usr/bin/env bash
# The tight-anchor recipe (configs/finetune_pool_tight_anchor.yaml: the pool recipe with ppo.anchor_mean_std 0.3,
# rows tight-sS) against pretrained, the pool recipe (rows pool-sS) and SB3 at equal frames (docs/results/finetune.md).
#   bash scripts/tight_anchor_eval.sh        (about 15 minutes on 2 cores, after the three training runs)
# Training, three seeds side by side (~1,200 s each):
#   focalad-rl finetune --config configs/finetune_pool_tight_anchor.yaml --init pretrained/focalad-highway \
#     --out runs/finetune/issue15/G-sS --set ppo.seed=S --set progress=false
# Needs the pool runs E-s0..2 and the SB3 runs of scripts/finetune_eval.sh. Writes docs/results/finetune/tight_*,
# mined/tight-s*_b8.* and run_tight-s*.json. The adaptive attacks are deterministic per checkpoint: a result file
# already there is kept unless FORCE=1.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=.venv/bin/python
CLI=.venv/bin/focalad-rl
R=runs/finetune/issue15
OUT=docs/results/finetune
POLICIES=(pool-s0=$R/E-s0/checkpoints/last pool-s1=$R/E-s1/checkpoints/last pool-s2=$R/E-s2/checkpoints/last
          tight-s0=$R/G-s0/checkpoints/last tight-s1=$R/G-s1/checkpoints/last tight-s2=$R/G-s2/checkpoints/last
          sb3-discrete=runs/sb3/discrete-100k-d1.0-s0 sb3-trajectory=runs/sb3/trajectory-100k-d1.0-s0)
PAIRED=(focalad-highway:tight-s0 focalad-highway:tight-s1 focalad-highway:tight-s2
        pool-s0:tight-s0 pool-s1:tight-s1 pool-s2:tight-s2
        tight-s0:sb3-discrete tight-s0:sb3-trajectory tight-s1:sb3-discrete tight-s1:sb3-trajectory
        tight-s2:sb3-discrete tight-s2:sb3-trajectory)
TITLE="the tight-anchor recipe (tight: pool + ppo.anchor_mean_std 0.3) vs the pool recipe and SB3 at equal frames"

for D in 1.0 0.5; do
  $CLI evaluate --checkpoint pretrained/focalad-highway --closed-loop nominal adversarial --baselines "${POLICIES[@]}" \
    --episodes 40 --workers 2 --set closed_loop.difficulty=$D --out runs/evaluate/issue15_tight_d$D > /dev/null
  cp runs/evaluate/issue15_tight_d$D/metrics.json $OUT/tight_d$D.json
  $PY scripts/finetune_results.py $OUT/tight_d$D.json --out $OUT/tight_d$D.md \
    --title "Closed loop at difficulty $D: $TITLE" --paired "${PAIRED[@]}" \
    --commands "bash scripts/tight_anchor_eval.sh" > /dev/null
done

$CLI evaluate --checkpoint pretrained/focalad-highway --closed-loop $OUT/mined/focalad-highway_heldout40_b8.json \
  --baselines "${POLICIES[@]}" --workers 2 --out runs/evaluate/issue15_tight_mined > /dev/null
cp runs/evaluate/issue15_tight_mined/metrics.json $OUT/tight_mined_heldout40.json
$PY scripts/finetune_results.py $OUT/tight_mined_heldout40.json --out $OUT/tight_mined_heldout40.md \
  --title "The held-out mined set (mined against the pretrained planner): $TITLE" --paired "${PAIRED[@]}" \
  --commands "bash scripts/tight_anchor_eval.sh" > /dev/null

for S in 0 1 2; do
  $CLI evaluate --checkpoint $R/G-s$S/checkpoints/last --open-loop nominal-val adversarial-val \
    --data data/highway-lapses --set threads=1 --out runs/evaluate/issue15_ol_tight-s$S > /dev/null
  cp runs/evaluate/issue15_ol_tight-s$S/metrics.json $OUT/tight_open_loop-s$S.json
  cp $R/G-s$S/metrics.json $OUT/run_tight-s$S.json
done
$PY scripts/refinement_stats.py tight-s0=$R/G-s0/checkpoints/last tight-s1=$R/G-s1/checkpoints/last \
  tight-s2=$R/G-s2/checkpoints/last --out $OUT/tight_refinement_nominal_val.json

for S in 0 1 2; do
  [ -s $OUT/mined/tight-s${S}_b8.json ] && [ -z "${FORCE:-}" ] && continue
  $CLI mine --policy tight-s$S=$R/G-s$S/checkpoints/last --scenarios adversarial --base-seeds 600000:600010 \
    --budget 8 --workers 2 --out $OUT/mined/tight-s${S}_b8.json --name asr-tight-s$S > $OUT/mined/tight-s${S}_b8.txt
done
$PY scripts/asr_table.py docs/results/mined/focalad-highway_b8.json $OUT/mined/pool-s{0,1,2}_b8.json \
  $OUT/mined/tight-s{0,1,2}_b8.json --out $OUT/tight_asr_b8.md > /dev/null
