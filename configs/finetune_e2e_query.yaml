# focalad-rl finetune --config configs/finetune_e2e_query.yaml --init pretrained/focalad-highway --out runs/finetune/e2e-query
# finetune_e2e_gaps.yaml whose gap reading looks at every agent FocalAD encodes: one learned query per lane and side
# attends over all present agents' ELAI features and likeliest positions at 0.5 s and 1 s (head.lane_query), not
# over the head's own inputs, where the car behind in the next lane has almost no weight. Its regression is clipped
# in its own gradient group (gap_grad_norm), so the policy term's larger gradient does not swamp it in FocalAD.
# Still scene-only: the true gaps are a training target, never an input.
base: finetune_e2e_gaps.yaml
ppo:
  head:
    lane_query: true
  gap_grad_norm: 1.0
