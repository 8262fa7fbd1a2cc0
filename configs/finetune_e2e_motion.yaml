# focalad-rl finetune --config configs/finetune_e2e_motion.yaml --init pretrained/focalad-highway --out runs/finetune/e2e-motion
# finetune_e2e_tokens.yaml whose head also reads where each of ELAI's top-k agents will be: its most likely motion
# over the plan's 3 s from FocalAD's own motion head (ego frame), beside the plan it refines. The tokens carry the
# picks' geometry only through ELAI's features; this gives it to the lane choice in the plan's own units. Still
# scene-only: the motion is FocalAD's output.
base: finetune_e2e_tokens.yaml
ppo:
  head:
    agent_motion: true
