# Ablation row: ELAI on, FLA off
model: {use_elai: true, top_k: 5}
loss: {fla: 0.0}
