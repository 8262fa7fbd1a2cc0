# focalad-rl finetune --config configs/finetune_e2e_query_rule_anchor.yaml --init pretrained/focalad-highway --out runs/finetune/e2e-query-rule-anchor
# finetune_e2e_query_rule.yaml with the anchor scoring the head's mean shift on nominal states at σ 0.3 (its units)
# instead of the exploration σ. That recipe's open-loop nominal-val L2 rose +5.2 to +16.8%, and almost all of it is
# the head's mean refinement on nominal scenes: the network's own plan stays within +3.9% and the executed
# (mode, lane) is the argmax mode in the own lane on 99.9% of them (experiments/e2e_finetune/open_loop_parts.py).
base: finetune_e2e_query_rule.yaml
ppo:
  anchor_mean_std: 0.3
