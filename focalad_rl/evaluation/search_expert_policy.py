"""The ``search-expert`` reference row: the privileged :class:`~focalad_rl.envs.search_expert.SearchExpert` as an
evaluable policy (``act(obs, env)``, like the lookahead expert)."""

from __future__ import annotations

from typing import Any

import numpy as np

from focalad_rl.envs.search_expert import HORIZON_S, SearchExpert


class SearchExpertPolicy:
    """Plans by trying lane × acceleration candidates in copies of the simulator, through the same 2 Hz waypoint
    interface. ``privileged`` tells the evaluator to pass the env: ``act(obs, env)``.

    Args:
        horizon: seconds each candidate is simulated (see :mod:`focalad_rl.envs.search_expert`).
    """

    name = "search-expert"
    privileged = True

    def __init__(self, horizon: float = HORIZON_S):
        self.env_config: dict[str, Any] = {}
        self.horizon = horizon
        self._planner = None

    def act(self, obs: dict[str, np.ndarray], env=None) -> np.ndarray:
        if env is None:
            raise ValueError("search-expert is privileged: act(obs, env) needs the running env")
        if self._planner is None:
            self._planner = SearchExpert(self.horizon)
        return self._planner.plan(env)
