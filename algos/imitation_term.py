"""The imitation regulariser of fine-tuning: pretraining's loss on expert states, beside the RL terms (as RAD does).

With backbone parts learning, PPO's signal concerns only what is executed, and nothing stops the rest of the
network (the motion forecasts, the plan beyond the executed second, the scores ELAI was taught to rank with)
from drifting. Each actor step therefore adds

    bc_coeff · L_imitation(FocalAD(s), ground truth of s),   s ∈ nominal-train dataset samples,

with ``L_imitation`` the pretraining objective (:func:`focalad_rl.losses.imitation.imitation_loss`: plan and
motion winner-takes-all regression and classification, the FLA loss and the score supervision that keep ELAI's
supervision alive), weighted by the finetune section's ``imitation`` loss weights. It reaches only the backbone
(the refinement head is not in the imitation loss), so with the backbone frozen it is 0 by construction and is
not computed. The samples are loaded once; each step draws a fresh minibatch.
"""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDict

from focalad_rl.config import ConfigError
from focalad_rl.data import DatasetError
from focalad_rl.data.dataset import open_split
from focalad_rl.losses.config import LossConfig
from focalad_rl.losses.imitation import imitation_loss
from focalad_rl.model import FocalAD

LOAD_CHUNK = 1024  # samples copied out of the memory-mapped shards at a time


class ImitationTerm:
    """Pretraining's loss on ``samples`` dataset samples of ``data``'s ``split``, one minibatch per call.

    Args:
        data, split: the dataset (with ground-truth futures) and its split, e.g. nominal-train.
        samples: how many samples to load (drawn without replacement with ``seed``; all when fewer).
        batch_size: samples per minibatch.
        loss: the imitation weights (``LossConfig``).
        seed: seeds the sample choice and the minibatch draws.
        device: where the samples live.
    """

    def __init__(self, data: str | Path, split: str, samples: int, batch_size: int, loss: LossConfig,
                 seed: int = 0, device: str | torch.device = "cpu"):
        try:
            scenes = open_split(data, split)
        except DatasetError as err:
            raise ConfigError(f"finetune: anchor_data={str(data)!r}, anchor_split={split!r} (the imitation "
                              f"term's samples): {err}") from None
        order = torch.randperm(len(scenes), generator=torch.Generator().manual_seed(seed))[:samples]
        parts = [scenes[order[i:i + LOAD_CHUNK]] for i in range(0, len(order), LOAD_CHUNK)]
        self.samples = TensorDict.cat(parts).to(device) if len(parts) > 1 else parts[0].to(device)
        self.batch_size = min(int(batch_size), self.samples.numel())
        self.loss_config = loss
        self.generator = torch.Generator().manual_seed(seed + 1)

    def __call__(self, model: FocalAD) -> dict[str, torch.Tensor]:
        """The imitation loss terms of ``model`` on a fresh minibatch (``total`` differentiable, the rest
        detached)."""
        index = torch.randint(self.samples.numel(), (self.batch_size,), generator=self.generator)
        batch = self.samples[index.to(self.samples.device)]
        losses = imitation_loss(model(batch), batch, self.loss_config)
        return {k: v if k == "total" else v.detach() for k, v in losses.items()}
