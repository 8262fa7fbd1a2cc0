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

from focalad_rl import scene as S

#: env class (in envs/scenarios.py) of each registered scenario; the names come from the registry in scene.py
_CLASS_NAMES = {
    "nominal": "NominalEnv",
    "cut-in": "CutInEnv",
    "sudden-brake": "SuddenBrakeEnv",
    "tailgate": "TailgateEnv",
    "blind-spot": "BlindSpotEnv",
    "merge": "MergeEnv",
    S.MIXTURE: "AdversarialMixtureEnv",
}
SUITE_IDS = S.SUITE_IDS
_ENTRY = {S.env_id(name): _CLASS_NAMES[name] for name in (*S.SCENARIOS, S.MIXTURE)}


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
