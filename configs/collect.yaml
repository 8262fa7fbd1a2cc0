# focalad-rl collect --config configs/collect.yaml --out data/expert
# The shipped defaults (focalad_rl/data/config.py); sized to finish in well under 15 minutes on 2 cores.
nominal_train:            # the paper trains on nominal driving only
  episodes: 320
  seed_offset: 0          # seeds 0..319
  scenarios: [nominal]
  survived_only: true     # imitate only episodes the expert finished without a crash
nominal_val:
  episodes: 40
  seed_offset: 100000
  scenarios: [nominal]
  survived_only: true
adversarial_val:          # Challenger-style: only scenes the expert solved are kept
  episodes: 60
  seed_offset: 200000
  scenarios: [cut-in, sudden-brake, tailgate, blind-spot, merge]
  difficulty: 0.5
  survived_only: true
episode_duration: 21.0    # s; samples at t = 0 .. 15 s, each with its full 6 s future
workers: 2
shard_size: 4096          # samples per shard
progress: true
