# Ablation row: FocalAD with k = 3
model: {use_elai: true, top_k: 3}
loss: {fla: 1.0}
