# focalad-rl finetune --config configs/finetune_e2e_query_rule_anchor_calm_late.yaml --init pretrained/focalad-highway --out runs/finetune/e2e-query-rule-anchor-calm-late
# finetune_e2e_query_rule_anchor_calm.yaml with the anchor switched on half-way (after 51,200 of the 102,400
# frames). Without an anchor the head learns an early brake specific to merges; with the calm anchor from the
# first update it never does. Late, PPO has found the brake before the anchor holds calm traffic: whether the brake
# then survives tells whether the anchor kept it from being learned or takes it away wherever it is.
base: finetune_e2e_query_rule_anchor_calm.yaml
ppo:
  anchor_from_frames: 51200
