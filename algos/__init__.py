"""focalad_rl.algos: training algorithms (imitation pretraining, torchrl PPO fine-tuning, SB3 baseline).

This folder sits at the repository's top level but is installed as ``focalad_rl.algos`` through
``[tool.setuptools.package-dir]`` in pyproject.toml; ``import algos`` is deliberately not possible, since that
name belongs to an unrelated PyPI package.
"""
