# focalad-rl finetune --config configs/finetune_scene_gaps.yaml --init pretrained/focalad-highway --out runs/finetune/scene-gaps
# finetune_scene_motion.yaml with the learned gap reading of finetune_e2e_gaps.yaml: only the head and its gap net
# learn, FocalAD stays frozen (the head-only twin: learning in FocalAD is what differs).
base: finetune_scene_motion.yaml
ppo:
  head:
    learned_gaps: true
  gap_coeff: 1.0
