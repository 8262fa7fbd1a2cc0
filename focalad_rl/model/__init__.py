"""The FocalAD network: scene encoder, Ego-Local-Agents Interactor, parallel motion planner.

``make_model(ModelConfig())`` → :class:`FocalAD`, whose ``forward(scene)`` returns the keys in ``OUTPUT_KEYS``.
"""

from focalad_rl.model.config import ModelConfig
from focalad_rl.model.elai import ABSENT_SCORE, ELAI
from focalad_rl.model.focalad import OUTPUT_KEYS, FocalAD, make_model

__all__ = ["ABSENT_SCORE", "ELAI", "OUTPUT_KEYS", "FocalAD", "ModelConfig", "make_model"]
