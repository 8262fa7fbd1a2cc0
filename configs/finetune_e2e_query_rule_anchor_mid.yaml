# focalad-rl finetune --config configs/finetune_e2e_query_rule_anchor_mid.yaml --init pretrained/focalad-highway --out runs/finetune/e2e-query-rule-anchor-mid
# finetune_e2e_query_rule_anchor.yaml with the anchor scoring the head's mean shift at σ 0.6 instead of 0.3. At 0.3
# open-loop L2 stayed within +2.6% but merges failed as often as without fine-tuning on the validation block (62-75%
# against e2e-query-rule's 2.5-10%); for the head recipes σ 0.6 brought open loop inside +5% at a smaller cost.
base: finetune_e2e_query_rule_anchor.yaml
ppo:
  anchor_mean_std: 0.6
