# Ablation row: FocalAD with k = 7
model: {use_elai: true, top_k: 7}
loss: {fla: 1.0}
