#!/usr/bin/env bash
# The on-ramp mask of refinement.lane_availability (a lane beside the ego that ends sooner than its own is not
# offered for a lane change), checked on what is committed (experiments/finetune_recipes/README.md, "The ramp is no lane"):
#   bash experiments/finetune_recipes/ramp_mask_check.sh        (about 6 minutes on 2 cores)
# 1. the head shipped then (pool-s0, pretrained/focalad-highway-ppo until session 9) re-played with the mask: the
#    adversarial suite at difficulty 1.0 and 0.5, the held-out mined set and its attacks at B = 8, each compared
#    with the committed records, which were made without the mask;
# 2. reach-s2, the head that learned to escape merges onto the ramp, re-played the same way.
# Writes experiments/finetune_recipes/results/ramp_mask_check.txt; the evaluations go to runs/evaluate/mask_*.
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=.venv/bin/python
CLI=.venv/bin/focalad-rl
R=runs/finetune/issue15
OUT=experiments/finetune_recipes/results
LOG=$OUT/ramp_mask_check.txt
: > $LOG
for D in 1.0 0.5; do
  for P in pool-s0=E-s0 reach-s2=K-s2; do
    L=${P%%=*} RUN=${P#*=}
    $CLI evaluate --checkpoint $R/$RUN/checkpoints/last --closed-loop adversarial --episodes 40 --workers 2 \
      --set closed_loop.difficulty=$D --out runs/evaluate/mask_${L}_d$D > /dev/null
    FILE=$OUT/closed_loop_d$D.json
    [ $L = reach-s2 ] && FILE=$OUT/reach_d$D.json
    echo "adversarial suite, difficulty $D, $L:" >> $LOG
    $PY scripts/compare_records.py $FILE runs/evaluate/mask_${L}_d$D/metrics.json $L:last >> $LOG
    echo "failure % (blind-spot, cut-in, merge, sudden-brake, tailgate, pooled; Wilson 95%) with the mask:" >> $LOG
    $PY scripts/finetune_results.py runs/evaluate/mask_${L}_d$D/metrics.json --out runs/evaluate/mask_${L}_d$D/table.md \
      > /dev/null
    grep -m1 "^| last" runs/evaluate/mask_${L}_d$D/table.md >> $LOG
  done
done
$CLI evaluate --checkpoint $R/E-s0/checkpoints/last --closed-loop $OUT/mined/focalad-highway_heldout40_b8.json \
  --workers 2 --out runs/evaluate/mask_pool-s0_mined > /dev/null
echo "held-out mined set, pool-s0:" >> $LOG
$PY scripts/compare_records.py $OUT/mined_heldout40.json runs/evaluate/mask_pool-s0_mined/metrics.json pool-s0:last >> $LOG
$CLI mine --policy pool-s0=$R/E-s0/checkpoints/last --scenarios adversarial --base-seeds 600000:600010 \
  --budget 8 --workers 2 --out runs/evaluate/mask_pool-s0_b8.json --name asr-pool-s0 > /dev/null
echo "attacks at B = 8, pool-s0 (every draw's outcome, wall-clock excluded):" >> $LOG
$PY - $OUT/mined/pool-s0_b8.json runs/evaluate/mask_pool-s0_b8.json >> $LOG <<'EOF'
import json, sys
def draws(path):
    return [(b.get("scenario"), b.get("seed"), d["draw"], d["policy"]) for b in json.load(open(path))["bases"]
            for d in b["draws"]]
old, new = draws(sys.argv[1]), draws(sys.argv[2])
differ = sum(a != b for a, b in zip(old, new)) + abs(len(old) - len(new))
print(f"{len(new)} draws (committed {len(old)}), {differ} differ; attack success "
      f"{json.load(open(sys.argv[1]))['asr']['pooled']['rate']:.2f} -> {json.load(open(sys.argv[2]))['asr']['pooled']['rate']:.2f}")
EOF
cat $LOG
