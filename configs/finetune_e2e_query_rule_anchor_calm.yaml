# focalad-rl finetune --config configs/finetune_e2e_query_rule_anchor_calm.yaml --init pretrained/focalad-highway --out runs/finetune/e2e-query-rule-anchor-calm
# finetune_e2e_query_rule_anchor.yaml with the anchor on calm states only: nominal-train scenes where no present
# agent's criticality label exceeds 0.3 (93% of them). The states where a car is about to come close, as every
# adversary's opening does (88-100% of their first 3 s exceed 0.3), stay free for RL, so the σ 0.3 anchor holds
# the plan in ordinary traffic without also holding the brake a merge needs (experiments/e2e_finetune/
# anchor_criticality.py reads these shares from the dataset's labels).
base: finetune_e2e_query_rule_anchor.yaml
ppo:
  anchor_max_criticality: 0.3
