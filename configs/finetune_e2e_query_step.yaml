# focalad-rl finetune --config configs/finetune_e2e_query_step.yaml --init pretrained/focalad-highway --out runs/finetune/e2e-query-step
# finetune_e2e_query.yaml with the gap net in its own Adam group at a constant step of 1e-3 (gap_lr): its regression
# meets fresh targets every batch, and at the head's decaying 3e-4 the lane query under-fits (side lanes to ~16 m),
# where at 1e-3 the same module reads them to ~7 m on the frozen network. Still scene-only.
base: finetune_e2e_query.yaml
ppo:
  gap_lr: 1.0e-3
