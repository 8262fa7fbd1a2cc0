# focalad-rl baseline-sb3 --config configs/sb3_baseline.yaml --out runs/sb3/trajectory
# focalad-rl baseline-sb3 --config configs/sb3_baseline.yaml --set variant=discrete --out runs/sb3/discrete
# stable-baselines3 PPO from scratch on the adversarial mixture (schema: algos/sb3_baseline.py); from a behaviour
# clone of the expert instead: configs/sb3_bc.yaml.
# Speed: `python benchmarks/ppo_speed.py --frames 8192 --envs 4 --workers 1 --repeats 3 --json --config
# configs/finetune_safe.yaml ...` runs SB3 PPO beside our loop (experiments/e2e_finetune/results/
# ppo_speed_recipes.jsonl: 220 steps/s, median of 3, idle 2-core box),
# so the 100k steps below take ~8 minutes alone, longer when other jobs share the cores.
variant: trajectory          # trajectory: 12 waypoints normalised to [-1, 1]; discrete: DiscreteMetaAction
env_id: focalad/adversarial-v0
difficulty: 0.5
duration: 15.0               # s per training episode (30 decisions)
curriculum: null             # the env's fixed adversarial share; {start, end, ramp_fraction} ramps it as finetune does
total_steps: 100000          # decisions summed over envs
n_envs: 4
vec_env: dummy               # DummyVecEnv: on 2 cores subprocesses only add pickling
seed: 0                      # envs seeded 0..3, inside the training seed range 0..99_999
n_steps: 256                 # per env: 1024 decisions per PPO update
batch_size: 64
n_epochs: 10
learning_rate: 0.0003
gamma: 0.99
gae_lambda: 0.95
clip_range: 0.2
ent_coef: 0.0
threads: 1
device: cpu                  # SB3's MLPs are fastest on cpu; auto or cuda moves training and evaluation
bc_data: null                # no behaviour-cloning warm start (configs/sb3_bc.yaml sets one)
bc_train_split: nominal-train
bc_val_split: nominal-val
bc_epochs: 20
bc_batch_size: 256
bc_lr: 0.001
bc_log_std: null             # after BC: log of the clone's residual RMS per dim
evaluate: true               # score model.zip with the closed-loop protocol at the end
closed_loop:                 # the section evaluate and report call closed_loop too
  episodes_per_scenario: 10  # nominal + 5 adversarial scenarios, held-out seeds 500000..500009
  seed_base: 500000
  difficulty: 0.5
  duration: 15.0
  workers: 1
