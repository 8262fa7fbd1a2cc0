# Ablation row: full FocalAD (ELAI on, FLA on, k = 5)
model: {use_elai: true, top_k: 5}
loss: {fla: 1.0}
