"""The two-layer perceptron every encoder, scorer and head in the model is built from."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class MLP(nn.Module):
    """Linear → ReLU → Linear (→ ReLU if ``final_relu``): [..., in_dim] → [..., out_dim].

    Calls F.linear on its two nn.Linear children instead of running them as modules: at batch 1 the model's
    ~100 module calls were a tenth of the 3 ms latency budget.
    """

    def __init__(self, in_dim: int, hidden_dim: int, out_dim: int | None = None, final_relu: bool = False):
        super().__init__()
        self.fc1 = nn.Linear(in_dim, hidden_dim)
        self.fc2 = nn.Linear(hidden_dim, out_dim or hidden_dim)
        self.final_relu = final_relu

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.second(torch.relu(F.linear(x, self.fc1.weight, self.fc1.bias)))

    def second(self, hidden: torch.Tensor) -> torch.Tensor:
        """The second layer alone, for callers that build the hidden activation themselves."""
        out = F.linear(hidden, self.fc2.weight, self.fc2.bias)
        return torch.relu(out) if self.final_relu else out
