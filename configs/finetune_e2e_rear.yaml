# focalad-rl finetune --config configs/finetune_e2e_rear.yaml --init runs/pretrain/focalad-rear --out runs/finetune/e2e-rear
# finetune_e2e.yaml whose imitation term supervises ELAI's scores with the car behind in each next lane too
# (score_target critical_leader_or_rear), meant to start from a network pretrained the same way
# (configs/pretrain_rear.yaml), so that the actor and the critic read features that see the car a lane change
# must let pass.
base: finetune_e2e.yaml
imitation:
  score_target: critical_leader_or_rear
