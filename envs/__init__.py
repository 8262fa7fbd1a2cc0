"""focalad_rl.envs: the highway-env scenario suite (nominal and adversarial).

This folder sits at the repository's top level but is installed as ``focalad_rl.envs`` through
``[tool.setuptools.package-dir]`` in pyproject.toml; ``import envs`` is deliberately not possible, since that
name belongs to an unrelated PyPI package. Importing it registers the ``focalad/*`` gymnasium ids.
"""
