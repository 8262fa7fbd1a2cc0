"""focalad_rl.envs: the highway-env scenario suite (nominal and adversarial).

This folder sits at the repository's top level but is installed as ``focalad_rl.envs`` through
``[tool.setuptools.package-dir]`` in pyproject.toml; ``import envs`` is deliberately not possible, since that
name belongs to an unrelated PyPI package. Importing it registers the ``focalad/*`` gymnasium ids::

    import gymnasium as gym
    import focalad_rl.envs
    env = gym.make("focalad/cut-in-v0", config={"difficulty": 0.7})
"""

from __future__ import annotations

import gymnasium as gym

SUITE_IDS = (
    "focalad/nominal-v0",
    "focalad/cut-in-v0",
    "focalad/sudden-brake-v0",
    "focalad/tailgate-v0",
    "focalad/blind-spot-v0",
    "focalad/merge-v0",
    "focalad/adversarial-v0",
)
_ENTRY = {
    "focalad/nominal-v0": "NominalEnv",
    "focalad/cut-in-v0": "CutInEnv",
    "focalad/sudden-brake-v0": "SuddenBrakeEnv",
    "focalad/tailgate-v0": "TailgateEnv",
    "focalad/blind-spot-v0": "BlindSpotEnv",
    "focalad/merge-v0": "MergeEnv",
    "focalad/adversarial-v0": "AdversarialMixtureEnv",
}


def _register() -> None:
    for env_id, cls in _ENTRY.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=f"focalad_rl.envs.scenarios:{cls}")


def make(env_id: str, **kwargs):
    """``gymnasium.make`` with a clear error for unknown ids."""
    if env_id not in SUITE_IDS:
        raise ValueError(f"unknown scenario id '{env_id}' (known: {', '.join(SUITE_IDS)})")
    return gym.make(env_id, **kwargs)


_register()
