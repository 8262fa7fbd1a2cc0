# Ablation row: no ELAI and therefore no FLA (the SparseDrive analogue)
model: {use_elai: false}
loss: {fla: 0.0}
