# focalad-rl finetune --config configs/finetune_scene_tokens.yaml --init pretrained/focalad-highway --out runs/finetune/scene-tokens
# finetune_scene.yaml (only the head learns) with the head reading ELAI's top-k agents one by one as
# finetune_e2e_tokens.yaml does: the fair comparison for that recipe, which differs only in what learns.
base: finetune_scene.yaml
ppo:
  head:
    agent_tokens: true
