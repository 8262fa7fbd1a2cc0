# focalad-rl finetune --config configs/finetune.yaml --init pretrained/focalad-highway --out runs/finetune/focalad
# Defaults of algos/finetune.py and algos/ppo_config.py, with the budget of the shipped run
# (pretrained/focalad-highway-ppo): ~20k decisions, about 20 minutes on 2 CPU cores. minibatch 64 gives
# 24 gradient steps per batch: with 6 the fresh critic explained ~0 variance after 8 batches.
env_id: focalad/adversarial-v0
difficulty: 0.5
duration: 15.0
data: data/highway           # expert batches for the auxiliary imitation loss (the shipped run: data/highway-lapses)
imitation_split: nominal-train
imitation_batch_size: 32
checkpoint_every: 5
threads: 1
ppo:
  lr: 1.0e-4
  critic_lr: 3.0e-3
  lr_schedule: linear
  gamma: 0.99
  gae_lambda: 0.95
  clip_epsilon: 0.2
  entropy_coeff: 0.0
  critic_coeff: 0.5
  kl_coeff: 0.05
  imitation_coeff: 0.1
  epochs: 3
  minibatch_size: 64
  frames_per_batch: 512
  total_frames: 20480
  max_grad_norm: 0.5
  critic_warmup_iters: 3
  num_envs: 2
  collector: single
  curriculum: {start: 0.1, end: 0.9, ramp_fraction: 0.5}
  seed: 0
