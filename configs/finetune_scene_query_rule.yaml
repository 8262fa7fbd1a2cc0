# focalad-rl finetune --config configs/finetune_scene_query_rule.yaml --init pretrained/focalad-highway --out runs/finetune/scene-query-rule
# finetune_scene_query_step.yaml with the unsafe-lane term of finetune_e2e_query_rule.yaml: only the head and its
# gap net learn, FocalAD stays frozen (the head-only twin).
base: finetune_scene_query_step.yaml
ppo:
  unsafe_lane_coeff: 0.3
