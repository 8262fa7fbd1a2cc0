"""What the agent of an env of ours sees and does, chosen by config type: our scene and trajectory, or highway-env's.

``config["observation"]["type"]`` "Scene" is the scene of ``focalad_rl/scene.py`` (:class:`SceneObservation`) and
``config["action"]["type"]`` "Trajectory" the 12-number trajectory (:class:`TrajectoryAction`); any other type is
highway-env's, built by its factory (e.g. ``DiscreteMetaAction`` for the SB3 baselines). The suite's envs and the
stock adapters (``envs/stock.py``) set their spaces here.
"""

from __future__ import annotations

from highway_env.envs.common.action import action_factory
from highway_env.envs.common.observation import observation_factory

from focalad_rl.envs.actions import TrajectoryAction
from focalad_rl.envs.observation import SceneObservation

SCENE, TRAJECTORY = "Scene", "Trajectory"


def define_spaces(env) -> None:
    """Set ``env.observation_type`` / ``env.action_type`` from ``env.config`` (a missing type is ours) and the
    gymnasium ``observation_space`` / ``action_space`` they define."""
    obs_type = env.config["observation"].get("type", SCENE)
    act_type = env.config["action"].get("type", TRAJECTORY)
    env.observation_type = SceneObservation(env) if obs_type == SCENE else \
        observation_factory(env, env.config["observation"])
    env.action_type = TrajectoryAction(env) if act_type == TRAJECTORY else action_factory(env, env.config["action"])
    env.observation_space = env.observation_type.space()
    env.action_space = env.action_type.space()
