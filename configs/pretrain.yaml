# focalad-rl pretrain --config configs/pretrain.yaml --out runs/pretrain/focalad
# The shipped FocalAD recipe (pretrained/focalad-highway, trained with --set data=data/highway-lapses: see
# configs/collect.yaml); the baseline adds --set model.use_elai=false --set loss.fla=0
data: data/highway
train_split: nominal-train
val_splits: [nominal-val, adversarial-val]
model:
  hidden_dim: 64
  heads: 4
  encoder_layers: 2
  decoder_layers: 0
  dropout: 0.1
  ego_history: false     # current ego state only: with its past the planner copies its own motion (docs/results/superseded-2026-12-15/copycat.md)
  use_elai: true
  top_k: 5
  gamma: 1.0
  beta: 1.0
loss:
  motion: 1.0
  motion_cls: 0.5
  fla: 1.0
  plan: 1.0
  plan_cls: 0.5
  detach_fla_weights: true
optim:
  lr: 1.0e-3
  batch_size: 64
  epochs: 8
seed: 0
threads: 1
