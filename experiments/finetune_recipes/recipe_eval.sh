#!/usr/bin/env bash
# One more fine-tuning recipe (3 seeds, runs runs/finetune/issue15/<RUN>-s0..2, rows <LABEL>-sS) against pretrained,
# the pool recipe (rows pool-sS) and SB3 at equal frames (experiments/finetune_recipes/README.md):
#   bash experiments/finetune_recipes/recipe_eval.sh LABEL RUN "what the recipe is"        (about 12 minutes on 2 cores)
# e.g. bash experiments/finetune_recipes/recipe_eval.sh tight G "pool + ppo.anchor_mean_std 0.3" (experiments/finetune_recipes/tight_anchor_eval.sh).
# Needs the pool runs E-s0..2 and the SB3 runs of experiments/finetune_recipes/finetune_eval.sh. Writes experiments/finetune_recipes/results/LABEL_*,
# mined/LABEL-s*_b8.* and run_LABEL-s*.json. The adaptive attacks are deterministic per checkpoint: a result file
# already there is kept unless FORCE=1.
# Without those runs (they are not committed), REFERENCE=OTHER takes the pool and SB3 rows from OTHER's committed
# evaluations (experiments/finetune_recipes/results/OTHER_*.json, the same episodes) and plays only the pretrained planner and
# LABEL's seeds: e.g. REFERENCE=safe bash experiments/finetune_recipes/recipe_eval.sh safe9 T "the safe recipe, trained in session 9".
set -euo pipefail
cd "$(dirname "$0")/../.."
L=$1 RUN=$2 WHAT=$3
PY=.venv/bin/python
CLI=.venv/bin/focalad-rl
R=runs/finetune/issue15
OUT=experiments/finetune_recipes/results
OWN=($L-s0=$R/$RUN-s0/checkpoints/last $L-s1=$R/$RUN-s1/checkpoints/last $L-s2=$R/$RUN-s2/checkpoints/last)
POLICIES=(pool-s0=$R/E-s0/checkpoints/last pool-s1=$R/E-s1/checkpoints/last pool-s2=$R/E-s2/checkpoints/last
          "${OWN[@]}" sb3-discrete=runs/sb3/discrete-100k-d1.0-s0 sb3-trajectory=runs/sb3/trajectory-100k-d1.0-s0)
PAIRED=(focalad-highway:$L-s0 focalad-highway:$L-s1 focalad-highway:$L-s2 pool-s0:$L-s0 pool-s1:$L-s1 pool-s2:$L-s2
        $L-s0:sb3-discrete $L-s0:sb3-trajectory $L-s1:sb3-discrete $L-s1:sb3-trajectory
        $L-s2:sb3-discrete $L-s2:sb3-trajectory)
TITLE="the $L recipe ($WHAT) vs the pool recipe and SB3 at equal frames"
COMMAND="bash experiments/finetune_recipes/recipe_eval.sh $L $RUN \"$WHAT\""
REFERENCE=${REFERENCE:-}
if [ -n "$REFERENCE" ]; then
  POLICIES=("${OWN[@]}")
  COMMAND="REFERENCE=$REFERENCE $COMMAND"
fi
inputs() { [ -n "$REFERENCE" ] && echo "$OUT/${REFERENCE}_$1.json"; echo "$OUT/${L}_$1.json"; }  # reference first

for D in 1.0 0.5; do
  $CLI evaluate --checkpoint pretrained/focalad-highway --closed-loop nominal adversarial --baselines "${POLICIES[@]}" \
    --episodes 40 --workers 2 --set closed_loop.difficulty=$D --out runs/evaluate/issue15_${L}_d$D > /dev/null
  cp runs/evaluate/issue15_${L}_d$D/metrics.json $OUT/${L}_d$D.json
  $PY scripts/finetune_results.py $(inputs d$D) --out $OUT/${L}_d$D.md \
    --title "Closed loop at difficulty $D: $TITLE" --paired "${PAIRED[@]}" --commands "$COMMAND" > /dev/null
done

$CLI evaluate --checkpoint pretrained/focalad-highway --closed-loop $OUT/mined/focalad-highway_heldout40_b8.json \
  --baselines "${POLICIES[@]}" --workers 2 --out runs/evaluate/issue15_${L}_mined > /dev/null
cp runs/evaluate/issue15_${L}_mined/metrics.json $OUT/${L}_mined_heldout40.json
$PY scripts/finetune_results.py $(inputs mined_heldout40) --out $OUT/${L}_mined_heldout40.md \
  --title "The held-out mined set (mined against the pretrained planner): $TITLE" --paired "${PAIRED[@]}" \
  --commands "$COMMAND" > /dev/null

for S in 0 1 2; do
  $CLI evaluate --checkpoint $R/$RUN-s$S/checkpoints/last --open-loop nominal-val adversarial-val \
    --data data/highway-lapses --set threads=1 --out runs/evaluate/issue15_ol_$L-s$S > /dev/null
  cp runs/evaluate/issue15_ol_$L-s$S/metrics.json $OUT/${L}_open_loop-s$S.json
  cp $R/$RUN-s$S/metrics.json $OUT/run_$L-s$S.json
done
$PY experiments/finetune_recipes/refinement_stats.py $L-s0=$R/$RUN-s0/checkpoints/last $L-s1=$R/$RUN-s1/checkpoints/last \
  $L-s2=$R/$RUN-s2/checkpoints/last --out $OUT/${L}_refinement_nominal_val.json

for S in 0 1 2; do
  [ -s $OUT/mined/$L-s${S}_b8.json ] && [ -z "${FORCE:-}" ] && continue
  $CLI mine --policy $L-s$S=$R/$RUN-s$S/checkpoints/last --scenarios adversarial --base-seeds 600000:600010 \
    --budget 8 --workers 2 --out $OUT/mined/$L-s${S}_b8.json --name asr-$L-s$S > $OUT/mined/$L-s${S}_b8.txt
done
$PY scripts/asr_table.py experiments/shipped_results/results/mined/focalad-highway_b8.json $OUT/mined/pool-s{0,1,2}_b8.json \
  $OUT/mined/$L-s{0,1,2}_b8.json --out $OUT/${L}_asr_b8.md > /dev/null
