"""Plans that need neither training nor the simulator: constant velocity (lane keeping) and the null action.

``constant_velocity_plan`` is the "bite" baseline: it keeps the current speed and steers back to the lane
centre, blind to everyone else. The privileged expert is not a function of the observation: it drives the ego
inside the simulator (``config["ego_driver"] = "expert"``); :func:`null_action` is what to pass it.
"""

from __future__ import annotations

import numpy as np

from focalad_rl import scene as S

LANE_RETURN_TIME = 2.0  # s to steer back to the lane centre


def constant_velocity_plan(obs: dict[str, np.ndarray]) -> np.ndarray:
    """[12] ego-frame waypoints at the current speed, converging to the lane centre."""
    speed = float(obs["ego_status"][0])
    lane_offset = float(obs["ego_status"][3])  # m, left positive
    t = S.POLICY_DT * np.arange(1, S.PLAN_STEPS + 1)
    y = -lane_offset * np.clip(t / LANE_RETURN_TIME, 0.0, 1.0)
    return np.stack([speed * t, y], axis=1).astype(np.float32).reshape(-1)


def null_action() -> np.ndarray:
    """Any valid action; ignored when the expert drives."""
    return np.zeros(S.PLAN_STEPS * 2, dtype=np.float32)
