# focalad-rl finetune --config configs/finetune_e2e.yaml --init pretrained/focalad-highway --out runs/finetune/e2e
# End to end, scene only: finetune_scene.yaml with FocalAD itself learning (encoder, ELAI, planner and the head,
# each its own Adam rate; the backbone runs inside every minibatch in eval mode), pretraining's imitation loss on
# nominal-train samples beside the RL terms, and the prior and anchor on a frozen copy of the pretrained network.
base: finetune_scene.yaml
ppo:
  head:
    train: [all]
  encoder_lr: 1.0e-5
  elai_lr: 3.0e-5
  planner_lr: 3.0e-5
  bc_coeff: 1.0
  bc_batch_size: 64
