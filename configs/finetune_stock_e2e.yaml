# focalad-rl finetune --config configs/finetune_stock_e2e.yaml --init pretrained/focalad-highway --out runs/finetune/stock-e2e
# The end-to-end recipe (finetune_e2e.yaml: FocalAD itself learns, scene-only inputs, imitation term) in highway-env's
# own highway-fast-v0 behind our interface (envs/stock.py): no adversary, so no pool or curriculum.
base: finetune_e2e.yaml
env_id: focalad/stock-highway-fast-v0
duration: 30.0                  # s: the stock episode length of highway-fast-v0
env: !replace {}                # not the base's scenario_weights (our suite's): the stock env takes its own keys
pool:
  enabled: false
ppo:
  total_frames: 20000           # 0.5 s decisions; the SB3 anchors' documented budget is 2e4 steps
  frames_per_batch: 4000        # 5 whole batches
