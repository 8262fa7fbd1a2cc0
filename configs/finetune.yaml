# focalad-rl finetune --config configs/finetune.yaml --init pretrained/focalad-highway --out runs/finetune/accel
# The base every fine-tuning recipe overlays (`base: finetune.yaml`): the backbone frozen, PPO acts on the executed
# plan's acceleration (algos/actor.py), 25 batches of 4096 decisions on the adversarial mixture at difficulty 1.0.
env_id: focalad/adversarial-v0
difficulty: 1.0                 # where the pretrained planner fails most
duration: 15.0
env:
  scenario_weights: {cut-in: 2.0, merge: 2.0, sudden-brake: 1.0, blind-spot: 0.5, tailgate: 0.5}
checkpoint_every: 5
threads: 1
ppo:
  head:
    refinement: [acceleration]
    acceleration_std: 1.0
    train: [head]
  lr: 3.0e-4
  log_std_lr: 3.0e-4
  critic_lr: 1.0e-3
  lr_schedule: linear
  gamma: 0.99
  gae_lambda: 0.95
  clip_epsilon: 0.2
  entropy_coeff: 0.0
  kl_coeff: 0.01
  kl_target: 0.0
  epochs: 4
  minibatch_size: 256
  frames_per_batch: 4096
  total_frames: 102400
  max_grad_norm_actor: 0.5
  max_grad_norm_critic: 1.0
  normalize_returns: true
  critic_warmup_iters: 1
  critic_warmup_epochs: 20
  eval_every: 5
  eval_episodes: 4
  num_envs: 4
  collector: single
  curriculum: {start: 0.1, end: 0.9, ramp_fraction: 0.5}
  seed: 0
