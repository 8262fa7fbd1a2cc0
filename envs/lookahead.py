"""The lookahead expert: a privileged planner that drives the in-sim expert in a copy of the simulator.

At a decision it deep-copies the running env — the copy carries the RNGs, so its future is the real one's as
long as the ego does the same — lets the hardened IDM/MOBIL expert (:mod:`focalad_rl.envs.expert`) drive the
copy for the plan horizon, and returns the ego's path there as the ordinary [12] ego-frame trajectory action.
So it plans through exactly the interface a learned planner uses (2 Hz, 6 waypoints, the tracker), yet it sees
what every other car will do. It is

* the **solvability reference** of the closed-loop tables (a scenario it fails is hard to call fair),
* the **on-policy labeller** (DAgger: relabel the states a learner visits with its plan),
* the **certificate** of adversary mining (keep a draw only when it survives).

Cost: one copy plus 3 s of simulation per decision (≈ 6× the simulation of an ordinary episode).
"""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np

from focalad_rl import scene as S
from focalad_rl.envs.actions import trajectory_space

HORIZON_STEPS = S.PLAN_STEPS  # decisions simulated in the copy: 6 × 0.5 s = the plan's 3 s
HISTORY_SNAPSHOTS = S.HISTORY_FRAMES  # the copy keeps only the log it needs to step on


def simulator_copy(env):
    """An independent copy of ``env``'s unwrapped simulator (road, vehicles, scripts, RNGs, clock).

    The ground-truth log is cut to its last few snapshots first (the copy's steps only read the latest one, and
    copying a whole episode's log at every decision would cost O(T²)); the viewer is not copied.
    """
    base = env.unwrapped
    log = base.ground_truth
    short = replace(log, snapshots=list(log.snapshots[-HISTORY_SNAPSHOTS:]), collisions=list(log.collisions),
                    lapses=list(log.lapses), adversary_params=dict(log.adversary_params))
    memo = {id(log): short, id(getattr(base, "viewer", None)): None}
    return copy.deepcopy(base, memo)


def expert_future(env, steps: int = HORIZON_STEPS) -> tuple[np.ndarray, bool]:
    """Let the expert drive a copy of ``env`` for ``steps`` decisions.

    Returns:
        (ego world positions [steps, 2] at 0.5, 1.0, … s, m; whether the ego crashed or left the road in the copy).
    """
    positions, _, failed = expert_future_poses(env, steps)
    return positions, failed


def expert_future_poses(env, steps: int = HORIZON_STEPS) -> tuple[np.ndarray, np.ndarray, bool]:
    """:func:`expert_future` with the world headings [steps] (rad) as well: (positions, headings, failed)."""
    sim = simulator_copy(env)
    ego = sim.vehicle
    ego.driver = "expert"
    sim.config = {**sim.config, "ego_driver": "expert"}
    # lapse-free: a running lapse is cleared, and none starts since the copy advances by _simulate, not step
    # (lapses start in the suite env's step; a stock env has none)
    ego.lapse_acceleration = None
    positions, headings = np.zeros((steps, 2)), np.zeros(steps)
    failed = False
    for k in range(steps):
        sim.time += 1 / sim.config["policy_frequency"]  # AbstractEnv.step without the observation and reward
        sim._simulate(None)
        positions[k], headings[k] = ego.position, ego.heading
        if ego.crashed or not ego.on_road:
            positions[k + 1:], headings[k + 1:] = ego.position, ego.heading  # it stays where it ended
            failed = True
            break
    return positions, headings, failed


class LookaheadExpert:
    """The privileged planner as a reusable component: ``plan(env)`` → [12] ego-frame action (float32).

    ``last_future_failed`` says whether the expert itself crashed in the copy at the last decision (a draw the
    expert cannot survive from here).
    """

    name = "lookahead-expert"

    def __init__(self):
        self.last_future_failed = False

    def plan(self, env) -> np.ndarray:
        ego = env.unwrapped.vehicle
        world, self.last_future_failed = expert_future(env)
        plan, _ = S.world_to_ego(world, 0.0, ego.position, ego.heading)
        box = trajectory_space()
        return np.clip(plan.reshape(-1), box.low, box.high).astype(np.float32)
