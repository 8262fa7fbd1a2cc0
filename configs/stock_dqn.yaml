# focalad-rl baseline-stock --config configs/stock_dqn.yaml --set seed=1 --out runs/stock/dqn-s1
# SB3 DQN in stock highway-fast-v0 (Kinematics, DiscreteMetaAction, its own reward) with the settings of
# highway-env's scripts/sb3_highway_dqn.py (schema: algos/sb3_stock.py). Their budget: 2e4 steps.
algo: dqn
env_id: highway-fast-v0
total_steps: 20000           # 1 Hz decisions
seed: 0
threads: 1
device: cpu
dqn:
  net_arch: [256, 256]
  learning_rate: 0.0005
  buffer_size: 15000
  learning_starts: 200
  batch_size: 32
  gamma: 0.8
  train_freq: 1
  gradient_steps: 1
  target_update_interval: 50
  exploration_fraction: 0.1  # SB3's default (the script does not set it)
  exploration_final_eps: 0.05
