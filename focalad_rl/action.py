"""The trajectory action: the contract's other half, beside the scene (``focalad_rl/scene.py``).

An action is 6 ego-frame waypoints, 0.5 s apart: ``[x0, y0, x1, y1, ..., x5, y5]`` (12 floats), in the ego frame
at the decision time (x forward, y left, metres) for t = 0.5 ... 3.0 s. The env tracks them until the next
decision (``envs/actions.py``, ``envs/ego.py``) and refuses, never clips, an action outside the box; a policy
that wants its output inside clips to :func:`trajectory_space`'s bounds itself.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from focalad_rl import scene as S

X_RANGE = (-5.0, 130.0)  # m: beyond highway-env's 40 m/s top speed over 3 s, a little reversing room
Y_RANGE = (-20.0, 20.0)  # m: up to five lanes either side
ACTION_SHAPE = (S.PLAN_STEPS * 2,)


def trajectory_space() -> spaces.Box:
    """The action box: [12] float32, x in :data:`X_RANGE`, y in :data:`Y_RANGE` for every waypoint."""
    low = np.tile(np.array([X_RANGE[0], Y_RANGE[0]], dtype=np.float32), S.PLAN_STEPS)
    high = np.tile(np.array([X_RANGE[1], Y_RANGE[1]], dtype=np.float32), S.PLAN_STEPS)
    return spaces.Box(low=low, high=high, dtype=np.float32)


def check_trajectory(action) -> np.ndarray:
    """Validate an action and return it as [6, 2] float64 ego-frame waypoints.

    Raises:
        ValueError: naming the problem: not numeric, a wrong shape, a NaN or inf, a waypoint outside the box.
    """
    try:
        arr = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"trajectory action must be numeric, got {type(action).__name__}") from None
    if arr.shape not in (ACTION_SHAPE, (S.PLAN_STEPS, 2)):
        raise ValueError(f"trajectory action has shape {list(arr.shape)}, expected [12] or [6, 2] "
                         "(6 ego-frame waypoints x, y in m, 0.5 s apart)")
    arr = arr.reshape(S.PLAN_STEPS, 2)
    if not np.isfinite(arr).all():
        step = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
        raise ValueError(f"trajectory action waypoint {step} is not finite: {arr[step].tolist()}")
    for axis, (low, high) in enumerate((X_RANGE, Y_RANGE)):
        bad = (arr[:, axis] < low) | (arr[:, axis] > high)
        if bad.any():
            step = int(np.flatnonzero(bad)[0])
            name = "xy"[axis]
            raise ValueError(f"trajectory action waypoint {step} {name} = {arr[step, axis]:.3f} m is out of "
                             f"range [{low}, {high}]")
    return arr
