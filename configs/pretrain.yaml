# focalad-rl pretrain --config configs/pretrain.yaml --out runs/pretrain/focalad
# The shipped FocalAD recipe (pretrained/focalad-highway; data: the collect command in docs/results/README.md);
# the no-ELAI baseline (pretrained/sparsedrive-highway) adds --set model.use_elai=false --set loss.fla=0
# --set loss.score=0. Why each leader-aware switch: experiments/planner_ablation/README.md.
data: data/highway-lapses
train_split: nominal-train
val_splits: [nominal-val, adversarial-val]
model:
  hidden_dim: 64
  heads: 4
  encoder_layers: 2
  decoder_layers: 0
  dropout: 0.1
  ego_history: false     # current ego state only: with its past the planner copies its own motion (experiments/superseded-2026-12-15/copycat.md)
  use_elai: true
  top_k: 5
  gamma: 1.0
  beta: 1.0
  lane_features: true    # each agent's relation to the ego lane (focalad_rl/lane_relation.py)
  plan_attention: true   # the plan query reads the ego and agent tokens
  plan_modes: 1          # with 6 the argmax mode was the wrong one behind a close leader
  lane_prior: true       # plan residuals on "keep speed, follow your lane"
loss:
  motion: 1.0
  motion_cls: 0.5
  fla: 1.0
  plan: 1.0
  plan_cls: 0.5
  detach_fla_weights: true
  score: 1.0             # ELAI's scores supervised ...
  score_target: critical_or_leader  # ... with the critical agents and the in-lane leader
optim:
  lr: 1.0e-3
  batch_size: 64
  epochs: 4
seed: 0
threads: 1
