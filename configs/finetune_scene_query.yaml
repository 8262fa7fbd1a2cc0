# focalad-rl finetune --config configs/finetune_scene_query.yaml --init pretrained/focalad-highway --out runs/finetune/scene-query
# finetune_scene_gaps.yaml with the lane-query gap reading of finetune_e2e_query.yaml: only the head and its gap net
# learn, FocalAD stays frozen (the head-only twin: learning in FocalAD is what differs).
base: finetune_scene_gaps.yaml
ppo:
  head:
    lane_query: true
  gap_grad_norm: 1.0
