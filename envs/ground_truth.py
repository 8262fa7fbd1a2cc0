"""Ground-truth logging at policy frequency: every vehicle's state with a stable id, per decision step.

The env records one :class:`~focalad_rl.episode_log.Snapshot` after every policy step (and during warm-up), so
the scene history, the dataset builder's 6 s agent futures and 3 s ego futures, and the closed-loop metrics all
read the same log. The log's types and column names are the contract's (``focalad_rl/episode_log.py``).
"""

from __future__ import annotations

import numpy as np

from focalad_rl.envs.road import MAIN_EDGE
from focalad_rl.episode_log import (
    ACCELERATION,
    HEADING,
    LANE,
    LENGTH,
    SPEED,
    STATE_COLUMNS,
    VX,
    VY,
    WIDTH,
    EpisodeLog,
    Snapshot,
    X,
    Y,
)

# re-exported: the env code reads the columns from here
__all__ = [
    "ACCELERATION",
    "HEADING",
    "LANE",
    "LENGTH",
    "SPEED",
    "STATE_COLUMNS",
    "VX",
    "VY",
    "WIDTH",
    "EpisodeLog",
    "Snapshot",
    "X",
    "Y",
    "append_snapshot",
    "take_snapshot",
]


def stock_velocity_xy(vehicle) -> tuple[float, float]:
    """``vehicle.velocity`` (m/s, world frame) as two floats."""
    velocity = vehicle.velocity
    return float(velocity[0]), float(velocity[1])


def take_snapshot(vehicles, time: float, lanes_count: int, velocity_xy=stock_velocity_xy) -> Snapshot:
    """Record every vehicle's state (the ego must be ``vehicles[0]``); ``velocity_xy(vehicle)`` reads the velocity
    (the env passes the fast layer's reader when it is on: the same values, without building an array)."""
    count = len(vehicles)
    rows = []
    for v in vehicles:
        vx, vy = velocity_xy(v)
        lane = v.lane_index[2] if tuple(v.lane_index[:2]) == MAIN_EDGE else lanes_count
        x, y = v.position[0], v.position[1]
        rows.append((x, y, v.heading, vx, vy, v.speed, v.LENGTH, v.WIDTH, lane,
                     float(v.action.get("acceleration", 0.0))))
    states = np.array(rows, dtype=np.float64).reshape(count, len(STATE_COLUMNS))
    ids = np.array([v.agent_id for v in vehicles], dtype=np.int64)
    crashed = np.array([v.crashed for v in vehicles], dtype=bool)
    return Snapshot(time=float(time), ids=ids, states=states, crashed=crashed)


def append_snapshot(log: EpisodeLog, snap: Snapshot) -> None:
    """Append ``snap`` to ``log``, first logging (``log.collisions``) the vehicles that crashed since the previous
    snapshot, once each: ``{"time", "ids"}``."""
    if log.snapshots and snap.crashed.any():  # else no new collision to look for
        before = dict(zip(log.snapshots[-1].ids.tolist(), log.snapshots[-1].crashed.tolist()))
        new = [int(i) for i, c in zip(snap.ids, snap.crashed) if c and not before.get(int(i), False)]
        if new:
            log.collisions.append({"time": float(snap.time), "ids": new})
    log.snapshots.append(snap)
