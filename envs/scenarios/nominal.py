"""nominal: multi-lane highway, IDM/MOBIL traffic in a window that travels with the ego; no adversary."""

from __future__ import annotations

from focalad_rl.envs.base_env import FocalADEnv
from focalad_rl.envs.placement import random_lane
from focalad_rl.envs.registry import Scenario


def place(env, params, rng):
    return None, []


SCENARIO = Scenario("nominal", label="drive in traffic", ego_lane=random_lane, place=place)


class NominalEnv(FocalADEnv):
    """Multi-lane highway, IDM/MOBIL traffic in a window that travels with the ego."""

    SCENARIO = SCENARIO
