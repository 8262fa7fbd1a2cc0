# focalad-rl collect --config configs/collect.yaml --out data/expert
# The shipped defaults (focalad_rl/data/config.py): 676 episodes, 5.8 min measured on 2 shared cores.
nominal_train:            # the paper trains on nominal driving only
  episodes: 512
  seed_offset: 0          # seeds 0..511
  scenarios: [nominal]
  survived_only: true     # imitate only episodes the expert finished without a crash
  expert_lapse_rate: 0.0  # DART-style expert lapses per s; the shipped checkpoints' data (data/highway-lapses) used
                          # --set nominal_train.episodes=1600 --set nominal_train.expert_lapse_rate=0.1
nominal_val:
  episodes: 64
  seed_offset: 100000
  scenarios: [nominal]
  survived_only: true
adversarial_val:          # Challenger-style: only scenes the expert solved are kept
  episodes: 100           # 20 per adversarial type
  seed_offset: 200000
  scenarios: [cut-in, sudden-brake, tailgate, blind-spot, merge]
  difficulty: 0.5
  survived_only: true
episode_duration: 21.0    # s; samples at t = 0 .. 15 s, each with its full 6 s future
workers: 2
shard_size: 4096          # samples per shard
progress: true
