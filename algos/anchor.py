"""The anchor: keep the fine-tuned head at the pretrained plan where nothing is critical.

PPO fine-tunes on adversarial episodes, and the head it trains generalises to ordinary traffic too: the
fine-tuned heads braked or pushed −0.40 … +0.06 m/s² on average in nominal driving, which doubled open-loop L2
against the expert (0.157 → 0.27–0.33 m, issue #15), and the lane-changing heads changed lane in nominal episodes.
The anchor adds

    anchor_coeff · mean_s KL(π(· | s) ‖ π_prior(· | s)),   s ∈ expert-driven nominal dataset states,

to the PPO loss: the prior's mean refinement is 0 and its lane choice is keep, so on states like the expert's
the anchor pulls the head back to the pretrained plan, while the states where PPO has something to gain (the
adversarial ones) stay free, apart from the usual ``kl_coeff`` prior term. The backbone is frozen, so its outputs
on the anchor states are computed once here; a minibatch of them costs only a head pass.
"""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDict

from focalad_rl.algos.actor import CACHED_KEYS, FocalADActorCritic
from focalad_rl.config import ConfigError
from focalad_rl.data import DatasetError
from focalad_rl.data.dataset import open_split

ANCHOR_CHUNK = 512  # scenes per backbone pass while caching


@torch.no_grad()
def anchor_states(actor_critic: FocalADActorCritic, data: str | Path, split: str, samples: int, seed: int
                  ) -> TensorDict:
    """[S] the cached backbone outputs (``CACHED_KEYS``) of ``samples`` scenes of ``data``'s ``split`` drawn
    without replacement with ``seed`` (all of them when the split is smaller); ``ConfigError`` naming the
    dataset when it cannot be opened."""
    try:
        scenes = open_split(data, split)
    except DatasetError as err:  # no manifest, no such split, a bad shard: one line naming the file
        raise ConfigError(f"finetune: anchor_data={str(data)!r}, anchor_split={split!r}: {err}") from None
    order = torch.randperm(len(scenes), generator=torch.Generator().manual_seed(seed))[:samples]
    device = next(actor_critic.parameters()).device
    parts = []
    for start in range(0, len(order), ANCHOR_CHUNK):
        batch = scenes[order[start:start + ANCHOR_CHUNK]].to(device)
        parts.append(actor_critic.backbone(batch))
    return TensorDict({k: torch.cat([p[k] for p in parts]) for k in CACHED_KEYS}, batch_size=[len(order)])
