# focalad-rl demo (make demo). Every key is optional; these are the defaults (focalad_rl/commands/demo.py, DemoConfig).
# Run: focalad-rl demo --config configs/demo.yaml [--quick] [--set budgets.quick.finetune_frames=64]
quick: false                            # --quick: use budgets.quick
seed: 0                                 # PPO seed; closed-loop episodes use seeds 500000 + seed ..
pretrained: pretrained/focalad-highway  # required: the demo stops with instructions when it is missing
baselines:                              # shown beside the brief run when the directory exists
  focalad-highway-ppo: pretrained/focalad-highway-ppo
  # sparsedrive-highway: pretrained/sparsedrive-highway   # the no-ELAI baseline (adds closed-loop time)
workers: 2                              # processes for collection and closed loop
threads: 2                              # torch CPU threads
device: auto                            # fine-tuning and open loop: auto = cuda when available
num_envs: 2                             # parallel fine-tuning envs
cache_dir: cache                        # inside the run directory; a rerun into the same --out reuses it
progress: true
budgets:
  full:                                 # at most 10 minutes on 2 CPU cores
    minutes: 10
    train_episodes: 24
    val_episodes: 6
    adversarial_val_episodes: 10
    episode_duration: 12.0
    finetune_frames: 1024
    frames_per_batch: 256
    minibatch_size: 64
    epochs: 2
    critic_warmup_iters: 1
    finetune_duration: 10.0
    closed_loop_episodes: 6
    closed_loop_duration: 15.0
  quick:                                # at most 3 minutes
    minutes: 3
    train_episodes: 6
    val_episodes: 2
    adversarial_val_episodes: 5
    episode_duration: 8.0
    finetune_frames: 128
    frames_per_batch: 64
    minibatch_size: 32
    epochs: 1
    critic_warmup_iters: 1
    finetune_duration: 8.0
    closed_loop_episodes: 2
    closed_loop_duration: 10.0
