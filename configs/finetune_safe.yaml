# focalad-rl finetune --config configs/finetune_safe.yaml --init pretrained/focalad-highway --out runs/finetune/safe
# The recipe of pretrained/focalad-highway-ppo (seed 0, trained in session 9 = safe9-s0; runs safe-s0..2 and
# safe9-s0..2 of docs/results/finetune.md): the pooled recipe (configs/finetune_lane_anchor_pool.yaml) whose head
# also reads whether a car is cutting in and how far each lane reaches, and whose lane changes pass a lane-safety
# rule (focalad_rl/model/refinement.py, safe_lanes) in training as at evaluation: the pooled heads changed lanes
# into the blind-spot adversary.
env_id: focalad/adversarial-v0
difficulty: 1.0                 # where the pretrained planner fails (59% at 1.0 vs 3% at 0.5)
duration: 15.0
env:
  scenario_weights: {cut-in: 2.0, merge: 2.0, sudden-brake: 1.0, blind-spot: 2.0, tailgate: 2.0}
checkpoint_every: 5
pool:
  enabled: true
  share: 0.5                    # of the adversarial episodes; the rest drawn from the mixture as usual
  refresh_every: 2              # batches between refreshes (one more before the first batch)
  base_seeds: 2                 # per scenario and refresh, from the training mining range 700000+
  budget: 4
threads: 1
ppo:
  refinement: [acceleration]
  acceleration_std: 1.0
  lane_change: true             # tailgate is escaped only by a lane change (docs/results/finetune.md)
  lane_change_logit: -3.0
  hold_mode_decisions: 2        # a sampled change lasts 1 s: one lane over
  gap_features: true            # is the next lane free: the car behind in it is not among ELAI's agents
  cut_in_features: true         # do the next-lane cars drift into the ego lane: a cut-in before it is in the lane
  reach_features: true          # where the own and the side lanes end: an on-ramp ends inside the map
  lane_safety: true             # mask a change into a lane whose car behind or ahead is too close (safe_lanes)
  anchor_coeff: 0.5             # KL to the pretrained head on nominal-train states
  anchor_samples: 4096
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
