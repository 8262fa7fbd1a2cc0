# focalad-rl finetune --config configs/finetune_e2e_gaps_safe.yaml --init pretrained/focalad-highway --out runs/finetune/e2e-gaps-safe
# finetune_e2e_gaps.yaml with the hand-written lane-safety rule reading the learned gaps (refinement.safe_lanes of
# the prediction). Not scene-only (the rule is hand-written) but with no hand-built input: it asks whether FocalAD
# can learn the perception the rule needs, beside finetune_e2e_safe.yaml, whose rule reads the scene's gaps.
base: finetune_e2e_gaps.yaml
ppo:
  head:
    lane_safety: true
