# focalad-rl baseline-stock --config configs/stock_ppo.yaml --set seed=1 --out runs/stock/ppo-s1
# SB3 PPO in stock highway-fast-v0 (Kinematics, DiscreteMetaAction, its own reward) with the settings of
# highway-env's scripts/sb3_highway_ppo.py (schema: algos/sb3_stock.py). Their budget: 2e4 steps.
algo: ppo
env_id: highway-fast-v0
total_steps: 20000           # 1 Hz decisions summed over the 6 envs
seed: 0                      # envs seeded 0..5
threads: 1
device: cpu
ppo:
  net_arch: [256, 256]       # pi and vf, separate
  n_envs: 6                  # the script's n_cpu
  n_steps: 128               # batch_size * 12 // n_cpu
  batch_size: 64
  n_epochs: 10
  learning_rate: 0.0005
  gamma: 0.8
  vec_env: dummy             # the script's SubprocVecEnv; on 2 cores processes add only pickling
