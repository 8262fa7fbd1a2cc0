# focalad-rl baseline-sb3 --config configs/sb3_bc.yaml --out runs/sb3/bc
# The off-the-shelf pipeline: SB3's MlpPolicy fit to the expert's plans on nominal-train by behaviour cloning
# (algos/sb3_bc.py), then SB3 PPO (trajectory action) from the clone, trained where finetune_e2e.yaml trains:
# the adversarial mixture at difficulty 1.0, 15 s episodes, the same scenario weights and adversarial-share
# curriculum, the env's own reward, 102,400 decisions over 4 envs. The cloned policy alone: --set total_steps=0.
# What fine-tuning has and SB3 does not reproduce: the adversary pool (half the adversarial episodes replay
# adversaries mined against the policy in training; mining drives a FocalAD checkpoint), return normalisation,
# the critic warm-up, the KL to the pretrained prior, the anchor, and the imitation term beside the RL loss (here
# the expert data is used once, before PPO). PPO's own settings stay sb3_baseline.yaml's (1024 decisions per
# update, 10 epochs of 64), not fine-tuning's (4096, 4 epochs of 256, linear learning-rate decay).
# Measured on the shared 2-core box (one thread): the BC fit (20 epochs over 29,283 samples) takes ~6 s, plus
# ~2 s to read the dataset; the first 4096 decisions of PPO ran at ~260 decisions/s with updates, so the whole run
# should take roughly 7-10 minutes, plus ~1 minute for the closed-loop scoring.
base: sb3_baseline.yaml
difficulty: 1.0                 # finetune.yaml's: where the pretrained planner fails most
duration: 15.0
env:
  scenario_weights: {cut-in: 2.0, merge: 2.0, sudden-brake: 1.0, blind-spot: 2.0, tailgate: 2.0}
curriculum: {start: 0.1, end: 0.9, ramp_fraction: 0.5}  # adversarial share 0.1 → 0.9 over the first half
total_steps: 102400             # finetune.yaml's ppo.total_frames
n_envs: 4                       # finetune.yaml's ppo.num_envs
bc_data: data/highway-lapses    # finetune_e2e.yaml's anchor_data: the imitation term reads its nominal-train
bc_train_split: nominal-train
bc_val_split: nominal-val
bc_epochs: 20                   # the validation MSE levels off by ~20 epochs
bc_batch_size: 256
bc_lr: 0.001
bc_log_std: null                # log σ per dim = log of the clone's residual RMS (about -3 on x, -2.4 on y)
closed_loop:
  difficulty: 1.0
