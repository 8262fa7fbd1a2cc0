#!/usr/bin/env bash
# The tight-anchor recipe (the pool recipe with ppo.anchor_mean_std 0.3, rows tight-sS) against pretrained, the
# pool recipe and SB3 at equal frames (experiments/finetune_recipes/README.md).
#   bash experiments/finetune_recipes/tight_anchor_eval.sh        (about 12 minutes on 2 cores, after the three training runs)
# Training, three seeds side by side (~1,000 s each):
#   focalad-rl finetune --config configs/finetune_lane_anchor_pool.yaml --init pretrained/focalad-highway \
#     --out runs/finetune/issue15/G-sS --set ppo.seed=S --set ppo.anchor_mean_std=0.3 --set progress=false
exec bash "$(dirname "$0")/recipe_eval.sh" tight G "pool + ppo.anchor_mean_std 0.3"
