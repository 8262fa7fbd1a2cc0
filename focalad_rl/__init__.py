"""focalad-rl: reinforcement-learning fine-tuning of the FocalAD end-to-end driving planner.

Subpackages (``envs/`` and ``algos/`` live at the repository's top level and are mapped into this package by
``[tool.setuptools.package-dir]``; they are never importable as top-level ``envs`` / ``algos``):

- ``focalad_rl.scene``  the scene contract shared by every layer
- ``focalad_rl.envs``   highway-env scenarios (nominal + adversarial), trajectory action, scene observation
- ``focalad_rl.algos``  imitation pretraining, torchrl PPO fine-tuning, SB3 baseline
"""

__version__ = "0.1.0"
