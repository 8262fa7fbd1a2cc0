# focalad-rl finetune --config configs/finetune_safe.yaml --init pretrained/focalad-highway --out runs/finetune/safe
# The head recipe of pretrained/focalad-highway-ppo: finetune_lane_anchor_pool.yaml whose head also reads whether a
# car is cutting in and how far each lane reaches (hand-built readings), and whose lane changes pass a hand-written
# lane-safety rule (focalad_rl/model/refinement.py, safe_lanes) in training as at evaluation.
base: finetune_lane_anchor_pool.yaml
ppo:
  head:
    cut_in_features: true       # do the next-lane cars drift into the ego lane
    reach_features: true        # where the own and the side lanes end: an on-ramp ends inside the map
    lane_safety: true           # mask a change into a lane whose car behind or ahead is too close
