#!/usr/bin/env bash
# Before / after evaluation of the fine-tuning runs of issue #15 (experiments/finetune_recipes/README.md), every number from here.
#   bash experiments/finetune_recipes/finetune_eval.sh            (about 20 minutes on 2 cores; FORCE=1 also re-mines existing ASR files)
# Needs the three runs of the acceleration-only recipe (configs/finetune.yaml, seeds 0 1 2: runs A-sS,
# rows accel-sS), the three of the lane-change recipe (configs/finetune_lane.yaml: runs C-sS, rows lane-sS), the
# three of the anchored lane recipe (configs/finetune_lane_anchor.yaml: runs D-sS, rows anchor-sS), the three of
# the same with an online adversary pool (configs/finetune_lane_anchor_pool.yaml: runs E-sS, rows pool-sS), the two SB3
# baselines at equal frames and the mined held-out set, made by the commands in experiments/finetune_recipes/README.md;
# writes experiments/finetune_recipes/results/*. The adaptive attacks (step 3) are deterministic per checkpoint: a result file
# already there is kept unless FORCE=1.
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=.venv/bin/python
CLI=.venv/bin/focalad-rl
RUNS=runs/finetune/issue15
OUT=experiments/finetune_recipes/results
mkdir -p "$OUT/mined"
PPO=(accel-s0=$RUNS/A-s0/checkpoints/last accel-s1=$RUNS/A-s1/checkpoints/last accel-s2=$RUNS/A-s2/checkpoints/last
     lane-s0=$RUNS/C-s0/checkpoints/last lane-s1=$RUNS/C-s1/checkpoints/last lane-s2=$RUNS/C-s2/checkpoints/last
     anchor-s0=$RUNS/D-s0/checkpoints/last anchor-s1=$RUNS/D-s1/checkpoints/last anchor-s2=$RUNS/D-s2/checkpoints/last
     pool-s0=$RUNS/E-s0/checkpoints/last pool-s1=$RUNS/E-s1/checkpoints/last pool-s2=$RUNS/E-s2/checkpoints/last)
RECIPES=(accel:A lane:C anchor:D pool:E)  # row label : run letter
SB3=(sb3-discrete=runs/sb3/discrete-100k-d1.0-s0 sb3-trajectory=runs/sb3/trajectory-100k-d1.0-s0)
PAIRED=(focalad-highway:accel-s0 focalad-highway:accel-s1 focalad-highway:accel-s2
        focalad-highway:lane-s0 focalad-highway:lane-s1 focalad-highway:lane-s2
        focalad-highway:anchor-s0 focalad-highway:anchor-s1 focalad-highway:anchor-s2
        focalad-highway:pool-s0 focalad-highway:pool-s1 focalad-highway:pool-s2
        anchor-s0:pool-s0 anchor-s1:pool-s1 anchor-s2:pool-s2 accel-s0:pool-s0 accel-s1:pool-s1 accel-s2:pool-s2
        accel-s0:lane-s0 accel-s1:lane-s1 accel-s2:lane-s2 lane-s0:anchor-s0 lane-s1:anchor-s1 lane-s2:anchor-s2
        accel-s0:anchor-s0 accel-s1:anchor-s1 accel-s2:anchor-s2
        accel-s0:sb3-discrete accel-s0:sb3-trajectory accel-s1:sb3-discrete accel-s1:sb3-trajectory
        accel-s2:sb3-discrete accel-s2:sb3-trajectory lane-s0:sb3-discrete lane-s0:sb3-trajectory
        lane-s1:sb3-discrete lane-s1:sb3-trajectory lane-s2:sb3-discrete lane-s2:sb3-trajectory
        anchor-s0:sb3-discrete anchor-s0:sb3-trajectory anchor-s1:sb3-discrete anchor-s1:sb3-trajectory
        anchor-s2:sb3-discrete anchor-s2:sb3-trajectory pool-s0:sb3-discrete pool-s0:sb3-trajectory
        pool-s1:sb3-discrete pool-s1:sb3-trajectory pool-s2:sb3-discrete pool-s2:sb3-trajectory)

# 1. the standard suite, 40 held-out episodes per scenario, at difficulty 0.5 and 1.0
for D in 0.5 1.0; do
  $CLI evaluate --checkpoint pretrained/focalad-highway --closed-loop nominal adversarial \
    --baselines "${PPO[@]}" "${SB3[@]}" idm-planner --episodes 40 --workers 2 \
    --set closed_loop.difficulty=$D --out runs/evaluate/issue15_d$D > /dev/null
  cp runs/evaluate/issue15_d$D/metrics.json $OUT/closed_loop_d$D.json
  $PY scripts/finetune_results.py $OUT/closed_loop_d$D.json --out $OUT/closed_loop_d$D.md \
    --title "PPO fine-tuning, closed loop at difficulty $D: pretrained vs 3 fine-tuned seeds of each recipe (accel: acceleration only; lane: acceleration + lane change; anchor: lane + side-lane gaps + nominal anchor; pool: anchor + online adversary pool, shipped) vs SB3 at equal frames" \
    --paired "${PAIRED[@]}" > /dev/null
done

# 2. the held-out mined set: adversaries mined against the pretrained planner on base seeds 600010 … 600049
cp runs/mine/issue15/focalad-highway_heldout40_b8.json $OUT/mined/focalad-highway_heldout40_b8.json
$CLI evaluate --checkpoint pretrained/focalad-highway --closed-loop $OUT/mined/focalad-highway_heldout40_b8.json \
  --baselines "${PPO[@]}" "${SB3[@]}" --workers 2 --out runs/evaluate/issue15_mined > /dev/null
cp runs/evaluate/issue15_mined/metrics.json $OUT/mined_heldout40.json
$PY scripts/finetune_results.py $OUT/mined_heldout40.json --out $OUT/mined_heldout40.md \
  --title "PPO fine-tuning on the held-out mined set (mined against the pretrained planner)" \
  --paired "${PAIRED[@]}" > /dev/null

# 3. adaptive attack success rate at B = 8 (same base seeds as experiments/shipped_results/results/asr_b8.md), after fine-tuning
for S in 0 1 2; do
  for R in "${RECIPES[@]}"; do
    L=${R%%:*}; RUN=${R##*:}
    [ -s $OUT/mined/$L-s${S}_b8.json ] && [ -z "${FORCE:-}" ] && continue
    $CLI mine --policy $L-s$S=$RUNS/$RUN-s$S/checkpoints/last --scenarios adversarial --base-seeds 600000:600010 \
      --budget 8 --workers 2 --out $OUT/mined/$L-s${S}_b8.json --name asr-$L-s$S > $OUT/mined/$L-s${S}_b8.txt
  done
done
for V in discrete trajectory; do  # SB3 PPO from scratch at the fine-tuning's frames
  [ -s $OUT/mined/sb3-${V}-100k_b8.json ] && [ -z "${FORCE:-}" ] && continue
  $CLI mine --policy sb3-$V=runs/sb3/$V-100k-d1.0-s0 --scenarios adversarial --base-seeds 600000:600010 \
    --budget 8 --workers 1 --out $OUT/mined/sb3-${V}-100k_b8.json --name asr-sb3-$V-100k > $OUT/mined/sb3-${V}-100k_b8.txt
done
$PY scripts/asr_table.py experiments/shipped_results/results/mined/focalad-highway_b8.json $OUT/mined/accel-s{0,1,2}_b8.json \
  $OUT/mined/lane-s{0,1,2}_b8.json $OUT/mined/anchor-s{0,1,2}_b8.json $OUT/mined/pool-s{0,1,2}_b8.json \
  $OUT/mined/sb3-{discrete,trajectory}-100k_b8.json --out $OUT/asr_b8.md > /dev/null

# 4. open loop, what each checkpoint executes (the fine-tuned ones: the refined plan)
for S in 0 1 2; do
  for R in "${RECIPES[@]}"; do
    L=${R%%:*}; RUN=${R##*:}
    $CLI evaluate --checkpoint $RUNS/$RUN-s$S/checkpoints/last --open-loop nominal-val adversarial-val \
      --data data/highway-lapses --out runs/evaluate/issue15_ol_$L-s$S > /dev/null
    cp runs/evaluate/issue15_ol_$L-s$S/metrics.json $OUT/open_loop_$L-s$S.json
  done
done

# what the heads do on nominal-val (why the open-loop L2 moves)
$PY experiments/finetune_recipes/refinement_stats.py accel-s0=$RUNS/A-s0/checkpoints/last accel-s1=$RUNS/A-s1/checkpoints/last \
  accel-s2=$RUNS/A-s2/checkpoints/last lane-s0=$RUNS/C-s0/checkpoints/last lane-s1=$RUNS/C-s1/checkpoints/last \
  lane-s2=$RUNS/C-s2/checkpoints/last anchor-s0=$RUNS/D-s0/checkpoints/last anchor-s1=$RUNS/D-s1/checkpoints/last \
  anchor-s2=$RUNS/D-s2/checkpoints/last pool-s0=$RUNS/E-s0/checkpoints/last pool-s1=$RUNS/E-s1/checkpoints/last \
  pool-s2=$RUNS/E-s2/checkpoints/last --out $OUT/refinement_nominal_val.json > /dev/null

# 5. the training runs
$PY experiments/finetune_recipes/finetune_runs.py accel-s0=$RUNS/A-s0 accel-s1=$RUNS/A-s1 accel-s2=$RUNS/A-s2 \
  lane-s0=$RUNS/C-s0 lane-s1=$RUNS/C-s1 lane-s2=$RUNS/C-s2 anchor-s0=$RUNS/D-s0 anchor-s1=$RUNS/D-s1 \
  anchor-s2=$RUNS/D-s2 pool-s0=$RUNS/E-s0 pool-s1=$RUNS/E-s1 pool-s2=$RUNS/E-s2 reward-B-s0=$RUNS/B-s0 \
  --out $OUT/training.md > /dev/null
for S in 0 1 2; do
  for R in "${RECIPES[@]}"; do cp $RUNS/${R##*:}-s$S/metrics.json $OUT/run_${R%%:*}-s$S.json; done
done
cp $RUNS/B-s0/metrics.json $OUT/run_reward-B-s0.json
