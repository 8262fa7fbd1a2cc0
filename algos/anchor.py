"""The anchor: keep the fine-tuned policy at the pretrained plan where nothing is critical.

PPO fine-tunes on adversarial episodes, and the policy it trains generalises to ordinary traffic too: fine-tuned
heads braked or pushed on average in nominal driving (which doubled open-loop L2 against the expert), and
lane-changing heads changed lane in nominal episodes. The anchor adds

    anchor_coeff · mean_s KL(π(· | s) ‖ π_prior(· | s)),   s ∈ expert-driven nominal dataset states,

to the PPO loss: the prior's mean refinement is 0 and its lane choice is keep, so on states like the expert's
the anchor pulls the policy back to the pretrained plan, while the states where PPO has something to gain (the
adversarial ones) stay free, apart from the usual ``kl_coeff`` prior term. ``ppo.anchor_max_criticality`` < 1 also
leaves out the nominal states where a car is about to come close (the dataset's ``critical`` label), the ones
that look like an adversary's opening. The prior's outputs on the anchor
states are computed once here (by the pretrained network); with the backbone frozen a minibatch of them costs only
a head pass, and with backbone parts learning the states keep their scenes for the live backbone pass.
"""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDict

from focalad_rl.algos.actor import SCENE_KEYS, FocalADActorCritic
from focalad_rl.algos.prior import RefinementPrior
from focalad_rl.config import ConfigError
from focalad_rl.data import DatasetError
from focalad_rl.data.dataset import open_split

ANCHOR_CHUNK = 512  # scenes per backbone pass while caching


@torch.no_grad()
def anchor_states(actor_critic: FocalADActorCritic, data: str | Path, split: str, samples: int, seed: int,
                  prior: RefinementPrior | None = None, max_criticality: float = 1.0) -> TensorDict:
    """[S] anchor states: ``samples`` scenes of ``data``'s ``split`` drawn without replacement with ``seed`` (all of
    them when the split is smaller), as the pretrained network's cached outputs (``CACHED_KEYS``); when the
    backbone learns (``prior`` then holds the pretrained copy), the scene keys plus those outputs under
    ``"prior"``. ``max_criticality`` < 1 draws only scenes where no present agent's ``critical`` label (the
    dataset's, in [0, 1]) exceeds it. ``ConfigError`` naming the dataset when it cannot be opened."""
    try:
        scenes = open_split(data, split)
    except DatasetError as err:  # no manifest, no such split, a bad shard: one line naming the file
        raise ConfigError(f"finetune: anchor_data={str(data)!r}, anchor_split={split!r}: {err}") from None
    order = torch.randperm(len(scenes), generator=torch.Generator().manual_seed(seed))
    order = order[:samples] if max_criticality >= 1.0 else _calm(scenes, order, samples, max_criticality)
    if len(order) == 0 and max_criticality < 1.0:
        raise ConfigError(f"finetune: ppo.anchor_max_criticality={max_criticality} leaves no scene of "
                          f"anchor_data={str(data)!r}, anchor_split={split!r} (allowed range [0, 1]; 1 keeps all)")
    device = next(actor_critic.parameters()).device
    parts = []
    for start in range(0, len(order), ANCHOR_CHUNK):
        batch = scenes[order[start:start + ANCHOR_CHUNK]].to(device)
        if actor_critic.backbone_learns:
            parts.append({k: batch[k] for k in SCENE_KEYS})
        else:
            parts.append(actor_critic.backbone(batch))
    states = TensorDict({k: torch.cat([p[k] for p in parts]) for k in parts[0]}, batch_size=[len(order)])
    if actor_critic.backbone_learns:
        if prior is None or prior.backbone is None:
            raise ValueError("anchor_states: a learning backbone needs the prior's frozen copy of the pretrained "
                             "network")
        prior.cache(states)
    return states


def scene_criticality(scene) -> torch.Tensor:
    """[...] the largest ``critical`` label [..., N] among the agents present now (0 with none present)."""
    present = scene["agents_valid"][..., -1].bool()
    return (scene["critical"] * present).amax(-1)


def _calm(scenes, order: torch.Tensor, samples: int, max_criticality: float) -> torch.Tensor:
    """The first ``samples`` indices of ``order`` whose :func:`scene_criticality` is at most ``max_criticality``
    (all such, if fewer)."""
    kept, count = [], 0
    for start in range(0, len(order), ANCHOR_CHUNK):
        index = order[start:start + ANCHOR_CHUNK]
        kept.append(index[scene_criticality(scenes[index]) <= max_criticality])
        count += len(kept[-1])
        if count >= samples:
            break
    return torch.cat(kept)[:samples]
