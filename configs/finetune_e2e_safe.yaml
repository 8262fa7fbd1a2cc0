# focalad-rl finetune --config configs/finetune_e2e_safe.yaml --init pretrained/focalad-highway --out runs/finetune/e2e-safe
# finetune_e2e.yaml (FocalAD itself learns, imitation term, frozen prior and anchor) with the head recipe's inputs
# back: the hand-built gap, cut-in and reach readings and the lane-safety rule of finetune_safe.yaml. Not scene-only:
# it asks whether letting FocalAD learn adds anything on top of the head recipe.
base: finetune_e2e.yaml
ppo:
  head:
    gap_features: true
    cut_in_features: true
    reach_features: true
    lane_safety: true
