"""The ground-truth log: what the env records of every vehicle at every decision step (the contract's record).

The env (``envs/ground_truth.py``, :func:`~focalad_rl.envs.ground_truth.take_snapshot`) writes one
:class:`Snapshot` per policy step, in highway-env's world frame; the scene history, the dataset builder's futures
and the closed-loop metrics read this one log, by the column names below.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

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
