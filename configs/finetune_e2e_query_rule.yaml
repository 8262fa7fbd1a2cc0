# focalad-rl finetune --config configs/finetune_e2e_query_rule.yaml --init pretrained/focalad-highway --out runs/finetune/e2e-query-rule
# finetune_e2e_query_step.yaml with the lane-safety rule as a training target (unsafe_lane_coeff): each actor step
# also lowers the probability of changing into a side lane the rule calls unsafe on the scene's true gaps. Nothing
# masks or reads the gaps when it drives: the lane choice must learn from FocalAD's outputs which lanes are open.
# Weight 0.3, from one-seed half-length pilots on the validation block (1, 0.3, 0.1): at 1 lane changes collapse.
base: finetune_e2e_query_step.yaml
ppo:
  unsafe_lane_coeff: 0.3
