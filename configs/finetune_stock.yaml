# focalad-rl finetune --config configs/finetune_stock.yaml --init pretrained/focalad-highway-ppo --out runs/finetune/stock
# The head recipe (finetune_safe.yaml) in highway-env's own highway-fast-v0 behind our interface (envs/stock.py):
# its traffic and densities, our scene, trajectory action and reward; no adversary, so no pool or curriculum.
# From the shipped planner, its head and critic continue (the prior and the KL anchor are the shipped head).
base: finetune_safe.yaml
env_id: focalad/stock-highway-fast-v0
duration: 30.0                  # s: the stock episode length of highway-fast-v0
env: !replace {}                # not the base's scenario_weights (our suite's): the stock env takes its own keys
pool:
  enabled: false
ppo:
  total_frames: 20000           # 0.5 s decisions; the SB3 anchors' documented budget is 2e4 steps
  frames_per_batch: 4000        # 5 whole batches: exactly the anchors' frames (4096 would collect 20480)
