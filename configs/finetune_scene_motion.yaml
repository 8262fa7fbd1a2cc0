# focalad-rl finetune --config configs/finetune_scene_motion.yaml --init pretrained/focalad-highway --out runs/finetune/scene-motion
# finetune_scene_tokens.yaml whose head also reads the top-k agents' most likely motion (ppo.head.agent_motion):
# the head-only twin of finetune_e2e_motion.yaml (the same inputs; only the head learns).
base: finetune_scene_tokens.yaml
ppo:
  head:
    agent_motion: true
