# focalad-rl finetune --config configs/finetune_e2e_query_rule_hindsight.yaml --init pretrained/focalad-highway --out runs/finetune/e2e-query-rule-hindsight
# finetune_e2e_query_rule.yaml with ELAI's scores also taught, on every actor step, which agents the batch's own
# episodes brought close to the ego in the next 6 s (algos/hindsight.py: the dataset's criticality formula on what
# the collected episode did, and the in-lane leader, as the imitation term's score target). Nominal data rarely has
# a car come close (6.8% of nominal-train scenes exceed 0.3); the adversarial episodes PPO collects do. Weight 3:
# on a 2,048-frame smoke run's one update the term's gradient norm was 0.86 at weight 1, the imitation term's 4.0
# and the policy term's 32, so 3 puts it at the imitation term's order (read from gradients, no episode outcome).
base: finetune_e2e_query_rule.yaml
ppo:
  hindsight_score_coeff: 3.0
