# focalad-rl finetune --config configs/finetune_pool_cut_in.yaml --init pretrained/focalad-highway --out runs/finetune/pool-cut-in
# As configs/finetune_pool_tight_anchor.yaml (the pool recipe with the anchor's mean term at sigma 0.3 m/s^2), and
# the head also reads whether the nearest next-lane cars drift and move into the ego lane (ppo.cut_in_features,
# lane_relation.side_lane_cut_ins). The tight anchor alone met open loop but lost the pool recipe's robustness:
# held at the pretrained plan in nominal-looking traffic, the head no longer slowed before merges. A merge or a
# squeeze shows first as lateral motion; this tests whether reacting to it replaces the precaution.
# Results: docs/results/finetune.md.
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
  cut_in_features: true         # is a next-lane car moving into the ego lane (a merge, a squeeze)
  anchor_coeff: 0.5             # KL to the pretrained head on nominal-train states
  anchor_mean_std: 0.3          # m/s^2: a 0.1 m/s^2 mean shift costs 0.056 nats, not 0.005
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
