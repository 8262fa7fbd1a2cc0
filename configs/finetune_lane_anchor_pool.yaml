# focalad-rl finetune --config configs/finetune_lane_anchor_pool.yaml --init pretrained/focalad-highway --out runs/finetune/lane-anchor-pool
# finetune_lane_anchor.yaml + half of the adversarial episodes replay adversaries mined against the policy being
# trained (algos/adversary_pool.py, refreshed every 2 batches).
base: finetune_lane_anchor.yaml
pool:
  enabled: true
  share: 0.5                    # of the adversarial episodes; the rest drawn from the mixture as usual
  refresh_every: 2              # batches between refreshes (one more before the first batch)
  base_seeds: 2                 # per scenario and refresh, from the training mining range 700000+
  budget: 4
