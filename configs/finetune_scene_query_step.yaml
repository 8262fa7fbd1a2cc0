# focalad-rl finetune --config configs/finetune_scene_query_step.yaml --init pretrained/focalad-highway --out runs/finetune/scene-query-step
# finetune_scene_query.yaml with the gap net at the constant step of finetune_e2e_query_step.yaml: only the head and
# its gap net learn, FocalAD stays frozen (the head-only twin).
base: finetune_scene_query.yaml
ppo:
  gap_lr: 1.0e-3
