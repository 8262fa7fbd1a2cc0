"""The ELAI value head: V(s) from the ego's interaction features (the frozen backbone's, see ``algos/actor.py``).

    V(s) = MLP([h_ego′ ‖ c_ego ‖ Σ_i α_i h_i^N ‖ ego_feature])

The no-ELAI baseline writes zeros for the three ELAI fields (see ``focalad_rl.model.FocalAD``); the encoder's ego
token ``ego_feature`` keeps its critic from being a constant.
"""

from __future__ import annotations

import torch
from torch import nn


class ValueMLP(nn.Module):
    """[..., D] × n_inputs → [..., 1]: Linear → Tanh → Linear → Tanh → Linear, in normalised return units.

    The last layer has CleanRL's critic gain 1.0, not the actor's 0.01: the returns it predicts are scaled to
    unit spread (``algos/return_scale.py``), and a near-zero output layer left the old critic predicting a
    constant (explained variance 0.004).
    """

    def __init__(self, feature_dim: int, num_inputs: int, hidden_dim: int = 128):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(feature_dim * num_inputs, hidden_dim), nn.Tanh(),
                                 nn.Linear(hidden_dim, hidden_dim), nn.Tanh(), nn.Linear(hidden_dim, 1))
        nn.init.orthogonal_(self.net[-1].weight, gain=1.0)
        nn.init.zeros_(self.net[-1].bias)

    def forward(self, *features: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat(features, dim=-1))
