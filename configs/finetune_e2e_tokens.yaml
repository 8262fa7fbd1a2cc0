# focalad-rl finetune --config configs/finetune_e2e_tokens.yaml --init pretrained/focalad-highway --out runs/finetune/e2e-tokens
# finetune_e2e.yaml whose head (and so the lane choice) also reads ELAI's top-k agents one by one, not only their
# α-weighted sum: the car behind in the next lane is in ELAI's top-5 on most lane-change decisions but gets almost
# no α, so the sum hides it. Still scene-only: the tokens are FocalAD's own features.
base: finetune_e2e.yaml
ppo:
  head:
    agent_tokens: true
