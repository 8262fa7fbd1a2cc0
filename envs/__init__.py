"""focalad_rl.envs: the highway-env scenario suite (nominal and adversarial).

This folder sits at the repository's top level but is installed as ``focalad_rl.envs`` through
``[tool.setuptools.package-dir]`` in pyproject.toml; ``import envs`` is deliberately not possible, since that
name belongs to an unrelated PyPI package. Importing it registers every scenario of ``envs/scenarios/`` and its
``focalad/<name>-v0`` gymnasium id (the registry: envs/registry.py)::

    import gymnasium as gym
    import focalad_rl.envs
    env = gym.make("focalad/cut-in-v0", config={"difficulty": 0.7})
"""

from __future__ import annotations

import gymnasium as gym

from focalad_rl.envs import scenarios  # noqa: F401  (registers every scenario and its focalad/* id)
from focalad_rl.envs.registry import ADVERSARIAL, SCENARIOS, SUITE_IDS
from focalad_rl.envs.stock import STOCK_IDS  # registers highway-env's own envs as focalad/stock-*

__all__ = ["ADVERSARIAL", "SCENARIOS", "STOCK_IDS", "SUITE_IDS", "make"]


def make(env_id: str, **kwargs):
    """``gymnasium.make`` with a clear error for unknown ids (the suite's and the stock adapters' ids)."""
    if env_id not in SUITE_IDS and env_id not in STOCK_IDS:
        raise ValueError(f"unknown scenario id '{env_id}' (known: {', '.join((*SUITE_IDS, *STOCK_IDS))})")
    return gym.make(env_id, **kwargs)
