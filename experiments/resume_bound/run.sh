#!/usr/bin/env bash
# Fine-tune resume bound (docs/reliability.md, issue #17.6): for seeds 0 1 2, an uninterrupted tiny fine-tune
# and the same fine-tune stopped by SIGINT after its 2nd of 4 PPO iterations and resumed with the printed
# command; then all six final checkpoints and the init play the same 20 held-out adversarial episodes.
# Run from the repository root:  bash experiments/resume_bound/run.sh   (about 7 minutes on the 2-core box)
# The committed outputs came from a frozen snapshot of commit 8ef709d, since others edit the working tree:
#   git archive 8ef709d | tar -x -C /tmp/frozen && cd /tmp/frozen && ln -s /work/main/.venv .venv
#   ln -s ../envs focalad_rl/envs && ln -s ../algos focalad_rl/algos      # the package-dir mapping
#   mkdir -p experiments/resume_bound && cp /work/main/experiments/resume_bound/{run.sh,summarize.py} experiments/resume_bound/
#   PYTHONPATH=$PWD CODE=8ef709d bash experiments/resume_bound/run.sh
set -euo pipefail
W=runs/resume_bound                 # scratch (git-ignored); the outputs kept are copied beside this script
OUT=experiments/resume_bound
NICE="nice -n 15"
FT=".venv/bin/focalad-rl finetune"
rm -rf "$W"; mkdir -p "$W"
if [ -n "${CODE:-}" ]; then echo "snapshot of $CODE" > "$OUT/code_version.txt"
else git rev-parse HEAD > "$OUT/code_version.txt"; git status --short -- envs focalad_rl algos >> "$OUT/code_version.txt"; fi
HASH() { find envs focalad_rl algos configs -name '*.py' -o -name '*.yaml' | sort | xargs sha256sum; }
HASH > "$W/code_before.sha"     # other people edit this tree: record which files change during the runs

# a small expert dataset for the imitation term of configs/finetune.yaml
$NICE .venv/bin/focalad-rl collect --out "$W/data" --set nominal_train.episodes=8 --set nominal_val.episodes=0 \
  --set adversarial_val.episodes=0 --set episode_duration=8.0 --set workers=1 --set progress=false

# 4 PPO iterations of 128 decisions each; everything else is configs/finetune.yaml
BUDGET=(--config configs/finetune.yaml --init pretrained/focalad-highway --set data=$W/data
        --set ppo.total_frames=512 --set ppo.frames_per_batch=128 --set ppo.critic_warmup_iters=1
        --set checkpoint_every=1 --set progress=false --set device=cpu)
for S in 0 1 2; do
  $NICE $FT "${BUDGET[@]}" --set ppo.seed=$S --out "$W/s$S-full"
  # interrupted: SIGINT as soon as iteration 1's checkpoint exists, so the run stops after iteration 2
  $NICE $FT "${BUDGET[@]}" --set ppo.seed=$S --out "$W/s$S-resumed" 2> "$W/s$S-stop.txt" & PID=$!
  until grep -qs '"iteration": 1' "$W/s$S-resumed/checkpoints/last/config.json"; do sleep 0.2; done
  kill -INT $PID; wait $PID || true
  cat "$W/s$S-stop.txt" >&2
  grep -q "at iteration 2 (256 frames)" "$W/s$S-stop.txt"     # the stop point this bound is about
  $NICE .venv/bin/focalad-rl finetune --config "$W/s$S-resumed/config.yaml" --out "$W/s$S-resumed" \
    --init pretrained/focalad-highway --resume                 # the command the stop line prints
done

# the same held-out episodes for every checkpoint: adversarial suite, 4 seeds x 5 scenarios = 20 episodes
BASE=()
for S in 0 1 2; do BASE+=("s$S-full=$W/s$S-full/checkpoints/last" "s$S-resumed=$W/s$S-resumed/checkpoints/last"); done
$NICE .venv/bin/focalad-rl evaluate --checkpoint pretrained/focalad-highway --closed-loop adversarial --episodes 4 \
  --workers 2 --set device=cpu --baselines "${BASE[@]}" --out "$W/eval" > "$W/eval.txt"

HASH > "$W/code_after.sha"
diff "$W/code_before.sha" "$W/code_after.sha" | sed -n 's/^> [0-9a-f]*  /changed during the runs: /p' >> "$OUT/code_version.txt" || true
for S in 0 1 2; do for K in full resumed; do cp "$W/s$S-$K/metrics.json" "$OUT/finetune_s$S-$K.json"; done
  cp "$W/s$S-stop.txt" "$OUT/stop_s$S.txt"; done
cp "$W/eval/metrics.json" "$OUT/closed_loop.json"; cp "$W/eval.txt" "$OUT/closed_loop.txt"
.venv/bin/python "$OUT/summarize.py" "$OUT" > "$OUT/summary.md"
