"""The ELAI value head: V(s) from the ego's interaction features, sharing FocalAD's backbone.

    V(s) = MLP([h_ego′ ‖ c_ego ‖ Σ_i α_i h_i^N])                       (FocalAD with ELAI)
    V(s) = MLP([h_ego′ ‖ c_ego ‖ Σ_i α_i h_i^N ‖ ego_feature])          (no-ELAI baseline)

The no-ELAI baseline writes zeros for the three ELAI fields (see ``focalad_rl.model.FocalAD``), so its value head
also reads the encoder's ego token ``ego_feature``; otherwise it would be a constant.
"""

from __future__ import annotations

import torch
from torch import nn
from torchrl.modules import ValueOperator

#: the ELAI features the value head reads (each [..., D])
ELAI_VALUE_KEYS = ("h_ego_prime", "c_ego", "topk_aggregate")
#: the no-ELAI baseline's inputs: the (zero) ELAI fields plus the encoder's ego token
BASELINE_VALUE_KEYS = ELAI_VALUE_KEYS + ("ego_feature",)


def value_input_keys(use_elai: bool) -> tuple[str, ...]:
    """The td keys the value head reads for a model with or without ELAI."""
    return ELAI_VALUE_KEYS if use_elai else BASELINE_VALUE_KEYS


class ValueMLP(nn.Module):
    """[..., D] × n_inputs → [..., 1]: Linear → Tanh → Linear → Tanh → Linear (returns, unitless reward sums).

    Tanh hidden layers and a small last layer follow the usual PPO critic initialisation, so initial values are
    near 0 and do not swamp the first GAE estimates.
    """

    def __init__(self, feature_dim: int, num_inputs: int, hidden_dim: int = 128):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(feature_dim * num_inputs, hidden_dim), nn.Tanh(),
                                 nn.Linear(hidden_dim, hidden_dim), nn.Tanh(), nn.Linear(hidden_dim, 1))
        nn.init.orthogonal_(self.net[-1].weight, gain=0.01)
        nn.init.zeros_(self.net[-1].bias)

    def forward(self, *features: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat(features, dim=-1))


def make_value_operator(feature_dim: int, use_elai: bool = True, hidden_dim: int = 128) -> ValueOperator:
    """The value operator: :func:`value_input_keys` → ``state_value`` [..., 1]."""
    keys = value_input_keys(use_elai)
    return ValueOperator(ValueMLP(feature_dim, len(keys), hidden_dim), in_keys=list(keys),
                         out_keys=["state_value"])
