# focalad-rl finetune --config configs/finetune_lane_anchor.yaml --init pretrained/focalad-highway --out runs/finetune/lane-anchor
# finetune_lane.yaml + the head reads the gaps ahead and behind in the next lanes (hand-built), an anchor keeps it
# at the pretrained plan on nominal expert states (algos/anchor.py), blind-spot weighted up.
base: finetune_lane.yaml
env:
  scenario_weights: {blind-spot: 2.0}
ppo:
  head:
    gap_features: true
  anchor_coeff: 0.5             # KL to the pretrained policy on nominal-train states
  anchor_samples: 4096
