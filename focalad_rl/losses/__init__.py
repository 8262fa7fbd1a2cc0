"""Imitation losses of FocalAD: winner-takes-all motion and planning, the Focal-Local-Agents loss, score metrics.

``imitation_loss(model(scene), scene, LossConfig())`` → dict of named scalars (``LOSS_KEYS``).
"""

from focalad_rl.losses.config import LossConfig
from focalad_rl.losses.fla import fla_loss, fla_weights
from focalad_rl.losses.imitation import LOSS_KEYS, imitation_loss
from focalad_rl.losses.score import score_bce, topk_hits, topk_recall
from focalad_rl.losses.wta import WTALoss, masked_mean, wta_loss

__all__ = ["LOSS_KEYS", "LossConfig", "WTALoss", "fla_loss", "fla_weights", "imitation_loss", "masked_mean",
           "score_bce", "topk_hits", "topk_recall", "wta_loss"]
