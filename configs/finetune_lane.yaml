# focalad-rl finetune --config configs/finetune_lane.yaml --init pretrained/focalad-highway --out runs/finetune/lane
# finetune.yaml + PPO also chooses keep / left / right lane, with tailgate and blind-spot weighted up (tailgate is
# escaped only by a lane change).
base: finetune.yaml
env:
  scenario_weights: {blind-spot: 1.0, tailgate: 2.0}
ppo:
  head:
    lane_change: true
    lane_change_logit: -3.0
  hold_mode_decisions: 2        # a sampled change lasts 1 s: one lane over
