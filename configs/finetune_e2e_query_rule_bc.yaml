# focalad-rl finetune --config configs/finetune_e2e_query_rule_bc.yaml --init pretrained/focalad-highway --out runs/finetune/e2e-query-rule-bc
# finetune_e2e_query_rule.yaml with the plan held closer to imitation: the planner's Adam step 3x lower (the
# encoder's 1e-5) and the imitation term 3x heavier. In that recipe the planner's gradient is ~95% the policy term's
# (33-35 against the imitation term's 2.0-2.4, then clipped together to 1), and the open-loop nominal-val L2 rose
# +5.2 to +16.8%; the recipe with the hand features and mask, whose plan needs no lane reading, stayed within +0.6%.
base: finetune_e2e_query_rule.yaml
ppo:
  planner_lr: 1.0e-5
  bc_coeff: 3.0
