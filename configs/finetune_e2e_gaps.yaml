# focalad-rl finetune --config configs/finetune_e2e_gaps.yaml --init pretrained/focalad-highway --out runs/finetune/e2e-gaps
# finetune_e2e_motion.yaml whose head also reads a learned gap reading: a small net predicts, from FocalAD's outputs
# alone, the gaps ahead and behind in the ego's and the next lanes, regressed on the training batch's true gaps
# (ppo.gap_coeff); the regression reaches FocalAD too, so its features learn to carry the cars a lane change meets.
# Still scene-only: the true gaps are a training target, never an input.
base: finetune_e2e_motion.yaml
ppo:
  head:
    learned_gaps: true
  gap_coeff: 1.0
