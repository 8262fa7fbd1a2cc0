# focalad-rl pretrain --config configs/pretrain_rear.yaml --out runs/pretrain/focalad-rear
# pretrain.yaml with ELAI's scores also supervised with the nearest car behind in each next lane (within 30 m,
# lane_relation.adjacent_rear): the car a lane change must respect, which the shipped network keeps in its top-k
# but gives almost no attention.
base: pretrain.yaml
loss:
  score_target: critical_leader_or_rear
