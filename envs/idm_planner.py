"""The IDM planner: a rule-based, non-privileged planner from the scene observation alone (our PDM-Closed).

In nuPlan a lane-following IDM planner beat the learned planners (Dauner et al., 2023, "Parting with
Misconceptions about Learning-based Vehicle Motion Planning"); every learned planner here is judged against this
one. At each decision, from the observation only (ego frame, :mod:`focalad_rl.scene`):

1. **Lanes**: lane centre lines of the map that run at least ``LANE_LOOKAHEAD`` ahead; the ego's lane is the
   one at lateral position ``-lane_offset``.
2. **Leader**: the nearest agent ahead whose box overlaps the lane corridor now or, at its observed lateral
   speed, within ``CUT_IN_HORIZON`` (cut-ins are seen early); its acceleration is estimated from the last two
   history frames.
3. **Rollout**: 3 s at 10 Hz of IDM (Treiber et al., 2000) towards the target speed, plus an emergency term that
   brakes up to 9 m/s² so the ego could stop behind the point where the leader stops at its current
   deceleration; the leader is predicted at constant acceleration (never reversing).
4. **Lateral**: back to the lane centre within ``LANE_RETURN_TIME``; with ``lane_change=True`` MOBIL
   (Kesting et al., 2007) may pick an adjacent lane from the observed neighbours (safe braking for the new
   follower, an incentive threshold, politeness), and the move takes ``IDM_LANE_CHANGE_TIME``.

The result is the ordinary [12] ego-frame action: 6 waypoints 0.5 s apart.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from focalad_rl import scene as S
from focalad_rl.constants import CORRIDOR_MARGIN, LANE_WIDTH, MAX_BRAKING, STOP_MARGIN
from focalad_rl.envs.actions import trajectory_space
from focalad_rl.envs.simple_plans import LANE_RETURN_TIME  # s to steer back to the lane centre

LANE_LOOKAHEAD = 60.0  # m a lane must continue ahead to count (the merge ramp ends)
CUT_IN_HORIZON = 1.0  # s of lateral extrapolation of neighbours
IDM_LANE_CHANGE_TIME = 3.0  # s this planner's lane change takes (its plan's lateral move)
SUBSTEP = 1.0 / S.SIMULATION_FREQUENCY  # s, the simulator's step


@dataclass(frozen=True)
class IDMParameters:
    """IDM and MOBIL parameters (highway-env's defaults for the ego where it has them)."""

    target_speed: float | None = None  # m/s; None = the observed speed limit
    max_acceleration: float = 3.0  # m/s² (highway-env COMFORT_ACC_MAX)
    comfortable_braking: float = 4.0  # m/s² (our ego's COMFORT_ACC_MIN)
    time_headway: float = 1.5  # s
    min_gap: float = 5.0  # m bumper to bumper at standstill
    delta: float = 4.0
    politeness: float = 0.1  # MOBIL
    safe_braking: float = 4.0  # m/s² the new follower may be asked to brake at most
    incentive: float = 0.2  # m/s² a lane change must gain


@dataclass(frozen=True)
class Neighbour:
    """An observed agent at the decision time (ego frame): position, velocity, acceleration, size."""

    x: float
    y: float
    vx: float
    vy: float
    ax: float
    length: float
    width: float


def idm_acceleration(speed: float, target: float, gap: float, leader_speed: float, p: IDMParameters) -> float:
    """IDM acceleration (m/s²) for a bumper ``gap`` (m; inf = free road) to a leader at ``leader_speed``."""
    free = 1.0 - (max(speed, 0.0) / max(target, 0.1)) ** p.delta
    if not np.isfinite(gap):
        return p.max_acceleration * free
    desired = p.min_gap + max(0.0, speed * p.time_headway + speed * (speed - leader_speed)
                              / (2 * np.sqrt(p.max_acceleration * p.comfortable_braking)))
    return p.max_acceleration * (free - (desired / max(gap, 0.1)) ** 2)


def emergency_acceleration(speed: float, gap: float, leader_speed: float, leader_acceleration: float) -> float:
    """Deceleration (negative, m/s²) needed to stop behind where the leader stops; 0 if none is needed."""
    if not np.isfinite(gap) or leader_acceleration >= 0.0 or speed <= 0.0:
        return 0.0
    leader_stop = leader_speed**2 / (2 * -leader_acceleration)
    room = gap + leader_stop - STOP_MARGIN
    if room <= 0.0:
        return -MAX_BRAKING
    needed = speed**2 / (2 * room)
    return -min(needed, MAX_BRAKING) if needed > 1.0 else 0.0


def observed_neighbours(obs: dict[str, np.ndarray]) -> list[Neighbour]:
    """Agents present in the current frame, with an acceleration from the last two frames (0 if unknown)."""
    agents, valid = np.asarray(obs["agents"], dtype=np.float64), np.asarray(obs["agents_valid"]).astype(bool)
    out = []
    for slot in np.flatnonzero(valid[:, -1]):
        now = agents[slot, -1]
        ax = (now[4] - agents[slot, -2, 4]) / S.POLICY_DT if valid[slot, -2] else 0.0
        out.append(Neighbour(float(now[0]), float(now[1]), float(now[4]), float(now[5]), float(ax),
                             float(now[6]), float(now[7])))
    return out


def lane_centres(obs: dict[str, np.ndarray]) -> np.ndarray:
    """Lateral positions (m, ego frame) at x = 0 of the lanes that continue ``LANE_LOOKAHEAD`` ahead, sorted."""
    lanes, valid = np.asarray(obs["map"], dtype=np.float64), np.asarray(obs["map_valid"]).astype(bool)
    out = []
    for m in range(lanes.shape[0]):
        x, y = lanes[m, valid[m], 0], lanes[m, valid[m], 1]
        if len(x) < 2 or x.min() > 0.0 or x.max() < LANE_LOOKAHEAD:
            continue
        out.append(float(np.interp(0.0, x, y)))
    return np.array(sorted(out))


def leader_in(lane_y: float, neighbours: list[Neighbour], ego_length: float, ahead: bool = True
              ) -> tuple[Neighbour | None, float]:
    """The nearest agent ahead (or behind) in the corridor of the lane at ``lane_y``, and the bumper gap (m)."""
    best, best_gap = None, np.inf
    for a in neighbours:
        reach = LANE_WIDTH / 2 + CORRIDOR_MARGIN + a.width / 2
        inside = abs(a.y - lane_y) < reach or abs(a.y + a.vy * CUT_IN_HORIZON - lane_y) < reach
        gap = (a.x if ahead else -a.x) - (a.length + ego_length) / 2
        if inside and gap > -0.5 * ego_length and (a.x > 0) == ahead and gap < best_gap:
            best, best_gap = a, gap
    return best, max(best_gap, 0.0) if best is not None else np.inf


class IDMPlanner:
    """``plan(obs)`` → [12] ego-frame waypoints (float32). Lane following by default; ``lane_change=True`` adds
    MOBIL."""

    name = "idm-planner"

    def __init__(self, parameters: IDMParameters | None = None, lane_change: bool = False):
        self.p = parameters or IDMParameters()
        self.lane_change = lane_change

    def plan(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        status = np.asarray(obs["ego_status"], dtype=np.float64)
        speed, lane_offset, limit = float(status[0]), float(status[3]), float(status[5])
        lane_angle = -float(status[4])  # the lanes' direction in the ego frame (status has the ego's rel. heading)
        target = self.p.target_speed if self.p.target_speed is not None else limit
        ego_length = float(obs["ego_hist"][-1, 6]) or 5.0
        neighbours = observed_neighbours(obs)
        own = -lane_offset
        lane_y, duration = own, LANE_RETURN_TIME
        if self.lane_change:
            choice = self._mobil(own, speed, target, neighbours, ego_length, lane_centres(obs), lane_angle)
            if choice is not None:
                lane_y, duration = choice, IDM_LANE_CHANGE_TIME
        leader, gap = leader_in(lane_y, neighbours, ego_length)
        if lane_y != own:  # while moving over, the current lane's leader still binds
            old, old_gap = leader_in(own, neighbours, ego_length)
            if old_gap < gap:
                leader, gap = old, old_gap
        x = self._rollout(speed, target, leader, gap)
        t = S.POLICY_DT * np.arange(1, S.PLAN_STEPS + 1)
        u = np.clip(t / duration, 0.0, 1.0)
        # lanes run at lane_angle in the ego frame; the offset to the target lane's centre line decays smoothly
        y = np.tan(lane_angle) * x + lane_y * (3 * u**2 - 2 * u**3)
        box = trajectory_space()
        return np.clip(np.stack([x, y], axis=1).reshape(-1), box.low, box.high).astype(np.float32)

    def _rollout(self, speed: float, target: float, leader: Neighbour | None, gap: float) -> np.ndarray:
        """Ego x (m) at 0.5 … 3 s under IDM + emergency braking behind a constant-acceleration leader."""
        x, v = 0.0, speed
        lx, lv, la = (gap, leader.vx, leader.ax) if leader is not None else (np.inf, 0.0, 0.0)
        out = []
        per_decision = round(S.POLICY_DT / SUBSTEP)
        for k in range(S.PLAN_STEPS * per_decision):
            g = lx - x
            a = idm_acceleration(v, target, g, lv, self.p)
            a = min(a, emergency_acceleration(v, g, lv, la)) if leader is not None else a
            a = max(a, -MAX_BRAKING, -v / SUBSTEP)
            x += v * SUBSTEP + 0.5 * a * SUBSTEP**2
            v += a * SUBSTEP
            if leader is not None:
                step_a = max(la, -lv / SUBSTEP)
                lx += lv * SUBSTEP + 0.5 * step_a * SUBSTEP**2
                lv += step_a * SUBSTEP
            if (k + 1) % per_decision == 0:
                out.append(x)
        return np.array(out)

    def _mobil(self, own: float, speed: float, target: float, neighbours: list[Neighbour], ego_length: float,
               lanes: np.ndarray, lane_angle: float) -> float | None:
        """The adjacent lane centre MOBIL prefers, or None to stay."""
        if abs(own) > 0.5:  # mid-manoeuvre: moving away from our lane's centre means a change is under way
            moving_left = -np.sin(lane_angle) * speed
            if moving_left * own < 0:
                ahead = own - np.sign(own) * LANE_WIDTH
                if len(lanes) and np.min(np.abs(lanes - ahead)) < 1.0:
                    return float(ahead)
            return None
        leader, gap = leader_in(own, neighbours, ego_length)
        stay = idm_acceleration(speed, target, gap, leader.vx if leader else 0.0, self.p)
        best, best_gain = None, self.p.incentive
        for lane_y in lanes:
            if not 0.5 * LANE_WIDTH < abs(lane_y - own) < 1.5 * LANE_WIDTH:
                continue
            new_leader, new_gap = leader_in(lane_y, neighbours, ego_length)
            follower, rear_gap = leader_in(lane_y, neighbours, ego_length, ahead=False)
            go = idm_acceleration(speed, target, new_gap, new_leader.vx if new_leader else 0.0, self.p)
            cost = 0.0
            if follower is not None:
                after = idm_acceleration(follower.vx, max(follower.vx, 0.1), rear_gap, speed, self.p)
                if after < -self.p.safe_braking or rear_gap < self.p.min_gap:
                    continue  # unsafe for the car that would be behind us
                before = idm_acceleration(follower.vx, max(follower.vx, 0.1), np.inf, 0.0, self.p)
                cost = self.p.politeness * (before - after)
            if new_gap < self.p.min_gap:
                continue
            gain = go - stay - cost
            if gain > best_gain:
                best, best_gain = float(lane_y), gain
        return best
