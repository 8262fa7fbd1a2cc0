#!/usr/bin/env bash
# The study's per-run measurements on the VALIDATION block and the dataset (nothing here touches the test block):
# changed tensors, open-loop L2 on nominal-val / adversarial-val, and, for the end-to-end runs, where ELAI looks
# (both networks on the same scenes, 20 episodes per adversarial type at difficulty 1.0). Waits for each run.
#   nohup bash experiments/e2e_finetune/analyse_runs.sh e2e-s1 e2e-s2 ... > runs/e2e-analyse.log 2>&1 &
set -euo pipefail
cd "$(dirname "$0")/../.."
STUDY=runs/finetune/e2e-study
R=experiments/e2e_finetune/results
for RUN in "$@"; do
  until [[ -e $STUDY/$RUN/metrics.json ]]; do sleep 30; done
  ln -sfn "../$RUN/checkpoints/last" "$STUDY/named/$RUN"
  C=$STUDY/named/$RUN
  echo "$(date -u +%FT%TZ) $RUN"
  case $RUN in
    sparse-*) INIT=pretrained/sparsedrive-highway ;;
    e2e-rear-*) INIT=runs/pretrain/focalad-rear/checkpoints/last ;;  # its own start (train.sh)
    *) INIT=pretrained/focalad-highway ;;
  esac
  [[ -e $R/changed_$RUN.json ]] || .venv/bin/python experiments/e2e_finetune/changed_tensors.py "$C" \
    --init "$INIT" --out "$R/changed_$RUN.json" > /dev/null
  if [[ ! -e $R/open_loop_$RUN.json ]]; then
    .venv/bin/focalad-rl evaluate --checkpoint "$C" --data data/highway-lapses --open-loop nominal-val adversarial-val \
      --set threads=1 --out "runs/evaluate/e2e-study-ol-$RUN" > "$R/open_loop_$RUN.txt"
    cp "runs/evaluate/e2e-study-ol-$RUN/metrics.json" "$R/open_loop_$RUN.json"
  fi
  if [[ $RUN == e2e-* && ! -e $R/same_scene_attention_$RUN.json ]]; then
    .venv/bin/python experiments/e2e_finetune/same_scene_attention.py "$C" --episodes 20 --difficulty 1.0 \
      --out "$R/same_scene_attention_$RUN.json" > "$R/same_scene_attention_$RUN.txt"
  fi
  if [[ $INIT != pretrained/* && ! -e $R/same_scene_attention_${RUN}_vs_start.json ]]; then  # RL's own share
    .venv/bin/python experiments/e2e_finetune/same_scene_attention.py "$C" --reference "$INIT" --episodes 20 \
      --difficulty 1.0 --out "$R/same_scene_attention_${RUN}_vs_start.json" > "$R/same_scene_attention_${RUN}_vs_start.txt"
  fi
done
echo "$(date -u +%FT%TZ) done"
