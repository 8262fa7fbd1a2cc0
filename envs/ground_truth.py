"""Ground-truth logging at policy frequency: every vehicle's state with a stable id, per decision step.

The env records one :class:`Snapshot` after every policy step (and during warm-up), so the scene history, the
dataset builder's 6 s agent futures and 3 s ego futures, and the closed-loop metrics all read the same log.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from focalad_rl.envs.fast_vehicles import velocity_xy
from focalad_rl.envs.road import MAIN_EDGE

#: Columns of ``Snapshot.states``.
STATE_COLUMNS = ("x", "y", "heading", "vx", "vy", "speed", "length", "width", "lane", "acceleration")
X, Y, HEADING, VX, VY, SPEED, LENGTH, WIDTH, LANE, ACCELERATION = range(len(STATE_COLUMNS))


@dataclass
class Snapshot:
    """All vehicles at one decision time, in highway-env's world frame.

    Attributes:
        time: s since the episode start (negative during warm-up).
        ids: [V] int64 stable vehicle ids; the ego is always row 0.
        states: [V, 10] float64, columns :data:`STATE_COLUMNS` (m, rad, m/s, m/s²; lane = lane id on its edge,
            the on-ramp is ``lanes_count``).
        crashed: [V] bool.
    """

    time: float
    ids: np.ndarray
    states: np.ndarray
    crashed: np.ndarray


@dataclass
class EpisodeLog:
    """The ground truth of one episode: snapshots plus what the scenario did."""

    scenario: str
    seed: int | None
    adversary_id: int  # -1 when the episode has no adversary
    adversary_params: dict[str, float]
    snapshots: list[Snapshot] = field(default_factory=list)
    collisions: list[dict] = field(default_factory=list)  # {"time", "ids": [a, b]} once per pair
    lapses: list[dict] = field(default_factory=list)  # expert lapses: {"start", "end" (s), "acceleration"}


def take_snapshot(vehicles, time: float, lanes_count: int) -> Snapshot:
    """Record every vehicle's state (the ego must be ``vehicles[0]``)."""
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
