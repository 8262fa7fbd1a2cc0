# focalad-rl finetune --config configs/finetune_scene.yaml --init pretrained/focalad-highway --out runs/finetune/scene
# Scene-only head: finetune_safe.yaml without the hand-built readings and the lane-safety rule. The head reads only
# FocalAD's outputs (the plan, its logits and ELAI's features); lane choices are masked only where the map has no
# lane (or the lane ends sooner than the ego's own). The policy's density is over the executed segment
# (ExecutedSegmentDistribution), as it must be once FocalAD learns. The backbone stays frozen: the fair comparison
# for finetune_e2e.yaml, which differs only in what learns.
base: finetune_safe.yaml
ppo:
  head:
    action: executed
    gap_features: false
    cut_in_features: false
    reach_features: false
    lane_safety: false
pool:
  background: true              # mine the current policy in a spawned process while training goes on
