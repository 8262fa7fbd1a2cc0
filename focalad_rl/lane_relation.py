"""How each agent relates to the ego's lane: lateral offset, same-lane flag, gap, closing speed, inverse TTC.

Part of the scene contract's vocabulary (pure functions of contract tensors, any batch shape): the model reads
these as inputs, the imitation loss uses :func:`in_lane_leader` (and optionally :func:`adjacent_rear`) as a
supervision target for ELAI, and the diagnostics measure against it. Why it exists: positions enter the network in
one 50 m scale, where "same lane" and "next lane" differ by 0.04 vs 0.08 input units, so nothing told the planner
which car is its leader.

Geometry in the ego frame (x forward, y left). The ego's lane centre passes ``-lane_offset`` to the side of the
ego and runs at ``-lane_heading`` (``ego_status`` holds the ego's heading relative to the lane).
"""

from __future__ import annotations

import torch

from focalad_rl.constants import LANE_WIDTH
from focalad_rl.scene import EGO_STATUS_NAMES

LANE_HALF_WIDTH = LANE_WIDTH / 2  # m
GAP_SCALE = 30.0  # m
RELATIVE_SPEED_SCALE = 10.0  # m/s: speeds relative to the ego (relative vx, closing, lateral) enter divided by it
MAX_INVERSE_TTC = 2.0  # 1/s (a TTC of 0.5 s or less)
LEADER_RANGE = 60.0  # m of bumper gap within which the in-lane leader counts
REAR_RANGE = 30.0  # m of bumper gap within which the car behind in a next lane counts (3 s at 10 m/s closing)
FEATURES = ("lane_dy", "same_lane", "gap", "relative_vx", "inverse_ttc")
NUM_FEATURES = len(FEATURES)

_OFFSET, _HEADING, _SPEED = (EGO_STATUS_NAMES.index(k) for k in ("lane_offset", "lane_heading", "speed"))


def lane_geometry(agents_now: torch.Tensor, ego_status: torch.Tensor, ego_length: torch.Tensor
                  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(lateral offset from the ego lane's centre line [..., N] m, signed bumper gap [..., N] m (+ ahead,
    − behind, 0 when the boxes overlap along x), agent speed along x minus the ego's [..., N] m/s).

    Args:
        agents_now: [..., N, 8] current-frame agent features. ego_status: [..., 6]. ego_length: [...] m.
    """
    x, y = agents_now[..., 0], agents_now[..., 1]
    centre = -ego_status[..., _OFFSET:_OFFSET + 1] - torch.tan(ego_status[..., _HEADING:_HEADING + 1]) * x
    half = (agents_now[..., 6] + ego_length.unsqueeze(-1)) / 2
    gap = torch.sign(x) * torch.clamp(x.abs() - half, min=0.0)
    return y - centre, gap, agents_now[..., 4] - ego_status[..., _SPEED:_SPEED + 1]


def lane_relation(agents_now: torch.Tensor, present: torch.Tensor, ego_status: torch.Tensor,
                  ego_length: torch.Tensor) -> torch.Tensor:
    """[..., N, 5] scaled features of :data:`FEATURES`, zeros for absent agents.

    inverse_ttc = closing speed / gap for the car ahead (closing = ego faster) and the car behind (closing = it
    is faster), clipped to :data:`MAX_INVERSE_TTC`; 0 when the gap opens.
    """
    dy, gap, relative = lane_geometry(agents_now, ego_status, ego_length)
    same_lane = (dy.abs() < LANE_HALF_WIDTH).to(agents_now.dtype)
    closing = torch.where(gap >= 0, -relative, relative).clamp(min=0.0)
    inverse_ttc = (closing / gap.abs().clamp(min=1.0)).clamp(max=MAX_INVERSE_TTC)
    features = torch.stack([dy / LANE_HALF_WIDTH, same_lane, (gap / GAP_SCALE).clamp(-3.0, 3.0),
                            relative / RELATIVE_SPEED_SCALE, inverse_ttc], dim=-1)
    return features * present.unsqueeze(-1).to(features.dtype)


def in_lane_leader(agents_now: torch.Tensor, present: torch.Tensor, ego_status: torch.Tensor,
                   ego_length: torch.Tensor, max_gap: float = LEADER_RANGE) -> torch.Tensor:
    """[..., N] bool: the nearest present agent ahead whose centre is in the ego's lane, within ``max_gap`` m."""
    dy, gap, _ = lane_geometry(agents_now, ego_status, ego_length)
    candidate = present & (agents_now[..., 0] > 0) & (dy.abs() < LANE_HALF_WIDTH) & (gap <= max_gap)
    distance = torch.where(candidate, agents_now[..., 0], torch.full_like(gap, float("inf")))
    nearest = distance.argmin(dim=-1, keepdim=True)
    return torch.zeros_like(candidate).scatter(-1, nearest, True) & candidate


def adjacent_rear(agents_now: torch.Tensor, present: torch.Tensor, ego_status: torch.Tensor,
                  ego_length: torch.Tensor, max_gap: float = REAR_RANGE) -> torch.Tensor:
    """[..., N] bool: in each next lane (left and right), the nearest present agent behind the ego whose centre is
    in that lane, within ``max_gap`` m of bumper gap: the car a lane change into that lane must let pass."""
    dy, gap, _ = lane_geometry(agents_now, ego_status, ego_length)
    behind = present.bool() & (agents_now[..., 0] < 0) & (gap >= -max_gap)
    out = torch.zeros_like(behind)
    for centre in (2 * LANE_HALF_WIDTH, -2 * LANE_HALF_WIDTH):
        candidate = behind & ((dy - centre).abs() < LANE_HALF_WIDTH)
        distance = torch.where(candidate, -agents_now[..., 0], torch.full_like(gap, float("inf")))
        nearest = distance.argmin(dim=-1, keepdim=True)
        out = out | (torch.zeros_like(candidate).scatter(-1, nearest, True) & candidate)
    return out


#: the lanes :func:`side_lane_gaps` describes, by their centre's offset from the ego lane's centre (y left)
GAP_LANES = (("own", 0.0), ("left", 2 * LANE_HALF_WIDTH), ("right", -2 * LANE_HALF_WIDTH))
GAP_NAMES = tuple(f"{lane}_{side}_{what}" for lane, _ in GAP_LANES for side in ("front", "rear")
                  for what in ("gap", "closing"))
NUM_GAP_FEATURES = len(GAP_NAMES)
MAX_GAP = 3.0  # in GAP_SCALE units (90 m): what an empty stretch of lane reads as


def _lane_sides(dy: torch.Tensor, present: torch.Tensor, ahead: torch.Tensor, lanes):
    """Per lane of ``lanes`` ((name, centre offset) pairs) and side (ahead, then behind): (centre m, [..., N] bool
    the present agents whose centre is in that lane, on that side)."""
    for _, centre in lanes:
        in_lane = present.bool() & ((dy - centre).abs() < LANE_HALF_WIDTH)
        for side in (ahead, ~ahead):
            yield centre, in_lane & side


def side_lane_gaps(agents_now: torch.Tensor, present: torch.Tensor, ego_status: torch.Tensor,
                   ego_length: torch.Tensor) -> torch.Tensor:
    """[..., 12] the nearest car ahead and behind in the ego's lane and in each neighbouring lane (:data:`GAP_NAMES`).

    Per lane and side: bumper gap / :data:`GAP_SCALE` (in [0, :data:`MAX_GAP`]; ``MAX_GAP`` when the side is
    empty) and closing speed / :data:`RELATIVE_SPEED_SCALE` (ego faster than the car ahead, or the car behind
    faster than the ego, is positive; 0 when empty). Whether a lane change is safe is a question about the car behind in the
    next lane, which the planner's ELAI features (the agents that matter to the current plan) need not contain.

    Args:
        agents_now: [..., N, 8]. present: [..., N] bool. ego_status: [..., 6]. ego_length: [...] m.
    """
    dy, gap, relative = lane_geometry(agents_now, ego_status, ego_length)
    ahead = agents_now[..., 0] >= 0
    empty = torch.full_like(gap, MAX_GAP)
    closing = torch.where(ahead, -relative, relative) / RELATIVE_SPEED_SCALE  # [..., N] > 0: the gap shrinks
    features = []
    for _, member in _lane_sides(dy, present, ahead, GAP_LANES):
        distance = torch.where(member, (gap.abs() / GAP_SCALE).clamp(max=MAX_GAP), empty)
        nearest = distance.argmin(dim=-1, keepdim=True)
        found = member.gather(-1, nearest).squeeze(-1)
        features.append(distance.gather(-1, nearest).squeeze(-1))
        features.append(closing.gather(-1, nearest).squeeze(-1) * found.to(gap.dtype))
    return torch.stack(features, dim=-1)


#: per next lane (left, right) and side, the nearest car's position across its lane and its speed into the ego's
CUT_IN_NAMES = tuple(f"{lane}_{side}_{what}" for lane, _ in GAP_LANES[1:] for side in ("front", "rear")
                     for what in ("drift", "approach"))
NUM_CUT_IN_FEATURES = len(CUT_IN_NAMES)


def side_lane_cut_ins(agents_now: torch.Tensor, present: torch.Tensor, ego_status: torch.Tensor,
                      ego_length: torch.Tensor) -> torch.Tensor:
    """[..., 8] whether the nearest car ahead and behind in each next lane moves into the ego's lane
    (:data:`CUT_IN_NAMES`).

    The nearest car by bumper gap per lane and side, as in :func:`side_lane_gaps`. Per car: drift, how far its
    centre sits from its own lane's centre toward the ego lane / :data:`LANE_HALF_WIDTH` (0 centred, 1 on the
    boundary, negative away), and approach, its lane-frame lateral speed toward the ego lane /
    :data:`RELATIVE_SPEED_SCALE` (a 4 m merge over 1 s reads 0.4); both 0 when the side is empty. A car that
    merges into the ego lane starts as a next-lane car, and a gap alone says nothing about it until it is in the lane.

    Args:
        agents_now: [..., N, 8]. present: [..., N] bool. ego_status: [..., 6]. ego_length: [...] m.
    """
    dy, gap, _ = lane_geometry(agents_now, ego_status, ego_length)
    heading = ego_status[..., _HEADING:_HEADING + 1]
    lateral_speed = agents_now[..., 4] * torch.sin(heading) + agents_now[..., 5] * torch.cos(heading)  # left +
    ahead = agents_now[..., 0] >= 0
    features = []
    for centre, member in _lane_sides(dy, present, ahead, GAP_LANES[1:]):
        toward = -1.0 if centre > 0 else 1.0  # the ego lane lies to the right of the left lane, and vice versa
        distance = torch.where(member, gap.abs(), torch.full_like(gap, float("inf")))
        nearest = distance.argmin(dim=-1, keepdim=True)
        found = member.gather(-1, nearest).squeeze(-1).to(gap.dtype)
        drift = toward * (dy - centre) / LANE_HALF_WIDTH
        approach = toward * lateral_speed / RELATIVE_SPEED_SCALE
        features.append(drift.gather(-1, nearest).squeeze(-1) * found)
        features.append(approach.gather(-1, nearest).squeeze(-1) * found)
    return torch.stack(features, dim=-1)
