"""PlanRefinement: a small head that adjusts the part of FocalAD's plan the tracker executes.

The plan is re-issued every 0.5 s and the tracker only executes its first 0.5 s, which depends on the first two
waypoints alone. PPO therefore acts on a low-dimensional *refinement* of the plan rather than on its 12
coordinates (noise, log-probs and KL on waypoints 2–5 would score moves that never reach the simulator). A
refinement is, per decision,

    acceleration   a  (m/s², in :data:`REFINEMENT_BOUNDS`): added to the plan as ½ a t² along x,
    lateral_offset d  (m, ±4): added as d · t / 3 along y,

both of which move waypoints 0 and 1 (so every dimension changes the simulator). Both act over the first
:data:`EXECUTED_HORIZON` (1 s: waypoints 0 and 1, which the tracker follows until the next decision) and are
then held: past 1 s the plan keeps its own velocity profile, so the waypoints nobody follows stay the backbone's
(a refinement of a m/s² kept for 3 s would move the last waypoint by 4.5 a, and open-loop L2 with it). The
tracker reads the plan's end only for its stop rule (``envs/tracker.py``: an end within 0.5 m means stop).

Optionally (``lane_change=True``) the head also picks a lane: keep, left or right (:data:`LANE_OPTIONS`). A
lane change moves the plan sideways by one lane width, blended in by a smoothstep over
:data:`LANE_CHANGE_TIME`; a lane that does not exist beside the ego, or ends sooner than its own (an on-ramp;
:func:`lane_availability`, from the scene's map), gets no probability, and with ``lane_safety=True`` neither does
a lane whose gaps are unsafe (:func:`safe_lanes`). The next decision plans from the new position, so a change
that is kept for a few decisions carries the ego across the lane boundary, where the backbone's lane-following
prior takes over.

The head reads the backbone's ELAI features and the plan itself and writes a mean refinement (zero at
initialisation: the refined plan is then exactly the pretrained plan), a state-independent log σ, and
corrections to the plan-mode logits (zero at initialisation too; a one-mode checkpoint has nothing to correct)
and to the lane logits (which start at ``lane_change_logit`` for a change, so the argmax starts at keep).

    head = PlanRefinement(feature_dim=64, plan_modes=1, spec=HeadSpec(refinement=["acceleration"]))
    mean, logits, log_std = head(out["plan_traj"], out["plan_logits"], *(out[k] for k in FEATURE_KEYS))
    waypoints = executed_waypoints(out["plan_traj"], logits.argmax(-1), mean, head.dims)   # [B, 12]
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn

from focalad_rl import scene as S
from focalad_rl.action import X_RANGE, Y_RANGE
from focalad_rl.constants import LANE_WIDTH
from focalad_rl.lane_relation import (
    GAP_LANES,
    GAP_SCALE,
    NUM_CUT_IN_FEATURES,
    NUM_GAP_FEATURES,
    RELATIVE_SPEED_SCALE,
    side_lane_cut_ins,
    side_lane_gaps,
)
from focalad_rl.model.executed_distribution import ExecutedPlanDistribution, executed_kl
from focalad_rl.model.executed_segment import SEGMENT, ExecutedSegmentDistribution, segment_kl
from focalad_rl.model.head_spec import REFINEMENT_BOUNDS, REFINEMENT_DIMS, HeadSpec
from focalad_rl.model.lane_query import NUM_SLOTS, LaneQuery

#: the backbone outputs the head (and the PPO critic) read, each [..., D]
FEATURE_KEYS = ("h_ego_prime", "c_ego", "topk_aggregate", "ego_feature")
#: the backbone outputs a head with ``agent_tokens`` also reads: [..., k, D] and [..., k] (bool)
TOKEN_KEYS = ("topk_tokens", "topk_valid")
#: the backbone output a head with ``agent_motion`` also reads (with ``topk_valid``): [..., k, 12, 2], m
MOTION_KEY = "topk_motion"
MOTION_READ_STEPS = S.PLAN_STEPS  # the head reads the picks' motion over the plan's horizon (0.5 … 3 s)
#: the backbone outputs a ``lane_query`` gap reading attends over: [..., N, D], [..., N] bool, [..., N, 12, 2] m
AGENT_KEYS = ("agent_features", "agents_present", "agent_motion")
QUERY_MOTION_STEPS = 2  # a lane query reads each agent's likeliest position at 0.5 s and 1 s
LOG_STD_BOUNDS = (-5.0, 2.0)  # log of the refinement's units: entropy bonuses cannot blow σ up
PLAN_SCALE = 30.0  # m: plan coordinates enter the head divided by this (a 3 s plan at 10 m/s is ~1)
_TIMES = tuple(S.POLICY_DT * (i + 1) for i in range(S.PLAN_STEPS))  # s: 0.5 … 3.0
_HORIZON = _TIMES[-1]
#: s: until the next decision the tracker follows waypoints 0 and 1 (envs/tracker.py): a refinement acts this long
EXECUTED_HORIZON = 2 * S.POLICY_DT
#: the lane choices of a head with ``lane_change=True``, and their lateral direction (ego frame, y left)
LANE_OPTIONS = ("keep", "left", "right")
_LANE_DIRECTION = (0.0, 1.0, -1.0)
LANE_CHANGE_TIME = 2.0  # s over which a lane change's lateral shift is blended in (smoothstep)
LANE_KEY = "lane_available"  # [..., 3] bool: which of LANE_OPTIONS exists beside the ego (keep always does)
GAP_KEY = "lane_gaps"  # [..., 12] nearest car ahead / behind in the ego's and each next lane (lane_relation.py)
CUT_IN_KEY = "lane_cut_ins"  # [..., 8] those next-lane cars' drift and lateral speed into the ego lane
REACH_KEY = "lane_reach"  # [..., 5] which lanes exist beside the ego and how far ahead each lane goes
NUM_REACH_FEATURES = 5
MAP_REACH = 90.0  # m: how far ahead the scene's map samples each lane (envs/observation.py MAP_AHEAD)
LANE_END_MARGIN = 10.0  # m: a lane beside that ends this much sooner than the ego's own is not offered (a ramp)
#: lane_safety: a change needs this bumper gap (m) to the nearest car ahead and behind in the target lane, plus
#: this many seconds of its closing speed (a MOBIL-style safety criterion on the gaps of lane_relation)
SAFE_GAP = 5.0
SAFE_REAR_TIME = 2.0  # s of the follower's closing speed: it must not have to brake hard for the ego
SAFE_FRONT_TIME = 1.0  # s of the ego's closing speed on the car it would follow
_MASKED_LOGIT = -1.0e4  # finite, so entropy and KL stay finite: exp() of it is exactly 0 in float32


def allowed_lanes(policy) -> torch.Tensor:
    """[..., 3] bool: the lanes (keep, left, right) a lane-change policy offers any probability."""
    return policy.logits.unflatten(-1, (-1, len(LANE_OPTIONS)))[..., 0, :] > _MASKED_LOGIT / 2


def lane_probabilities(policy) -> torch.Tensor:
    """[..., 3] P(keep), P(left), P(right) of a lane-change policy, summed over its plan modes."""
    return policy.logits.softmax(-1).unflatten(-1, (-1, len(LANE_OPTIONS))).sum(-2)


def policy_kl(p, q, mean_std: float | None = None) -> torch.Tensor:
    """[...] closed-form KL(p ‖ q) of two policies of the same kind (refinement or executed segment)."""
    if isinstance(p, ExecutedSegmentDistribution):
        return segment_kl(p, q, mean_std)
    return executed_kl(p, q, mean_std)


def check_dims(dims: Sequence[str]) -> tuple[str, ...]:
    """``dims`` as a tuple, or ``ValueError`` naming the unknown or repeated one."""
    dims = tuple(dims)
    for dim in dims:
        if dim not in REFINEMENT_BOUNDS:
            raise ValueError(f"refinement dimension {dim!r} is not one of {', '.join(REFINEMENT_DIMS)}")
    if len(set(dims)) != len(dims) or not dims:
        raise ValueError(f"refinement dimensions must be distinct and at least one, got {list(dims)}")
    return dims


def refinement_bounds(dims: Sequence[str]) -> tuple[torch.Tensor, torch.Tensor]:
    """(low [R], high [R]) of the refinement box for ``dims``."""
    low = torch.tensor([REFINEMENT_BOUNDS[d][0] for d in dims])
    high = torch.tensor([REFINEMENT_BOUNDS[d][1] for d in dims])
    return low, high


def refine_plan(plan: torch.Tensor, refinement: torch.Tensor, dims: Sequence[str],
                lane: torch.Tensor | None = None) -> torch.Tensor:
    """The plan [..., 6, 2] (ego frame, m) moved by ``refinement`` [..., R] (one value per entry of ``dims``),
    and by a lane change when ``lane`` [...] (an index into :data:`LANE_OPTIONS`) is given.

    An acceleration a adds ½ a t² and a lateral offset d adds d t / 3 up to :data:`EXECUTED_HORIZON`, held after.
    Forward positions never decrease and never go behind the ego: braking past a standstill stands still.
    """
    times = plan.new_tensor(_TIMES)  # [6]
    acting = times.clamp(max=EXECUTED_HORIZON)
    x, y = plan[..., 0], plan[..., 1]
    for i, dim in enumerate(dims):
        value = refinement[..., i:i + 1]
        if dim == "acceleration":
            x = x + 0.5 * value * acting.square()
        else:
            y = y + value * acting / _HORIZON
    if lane is not None:
        u = (times / LANE_CHANGE_TIME).clamp(max=1.0)
        direction = plan.new_tensor(_LANE_DIRECTION)[lane.long()].unsqueeze(-1)  # [..., 1]
        y = y + direction * LANE_WIDTH * (3 * u**2 - 2 * u**3)
    x = torch.cummax(x.clamp_min(0.0), dim=-1).values  # a car that brakes to a stop does not reverse
    return torch.stack([x, y], dim=-1)


def _lanes_beside(lane_map: torch.Tensor, map_valid: torch.Tensor, ego_status: torch.Tensor) -> torch.Tensor:
    """[..., 3, M] bool: which of the map's M lanes is the ego's own (keep), the one left and the one right of it —
    a lane centre within half a lane of where that lane should be, where the map's lanes cross x = 0."""
    valid = map_valid.bool()
    x, y = lane_map[..., 0], lane_map[..., 1]
    slope = lane_map[..., 3] / lane_map[..., 2].clamp_min(1e-3)  # dy/dx of the centre line
    y_at_ego = y - x * slope  # [..., M, P] the centre line extrapolated from each point to x = 0
    nearest = torch.where(valid, x.abs(), torch.full_like(x, float("inf"))).argmin(-1, keepdim=True)
    lane_y = y_at_ego.gather(-1, nearest).squeeze(-1)  # [..., M]
    lane_seen = valid.any(-1) & (x.abs().gather(-1, nearest).squeeze(-1) < 2 * LANE_WIDTH)
    own = -ego_status[..., 3:4]  # [..., 1] the ego lane's centre
    return torch.stack([((lane_y - (own + direction * LANE_WIDTH)).abs() < 0.5 * LANE_WIDTH) & lane_seen
                        for direction in _LANE_DIRECTION], dim=-2)


def _lane_ends(lane_map: torch.Tensor, map_valid: torch.Tensor, beside: torch.Tensor) -> torch.Tensor:
    """[..., 3] m: the forward x of the last mapped point of the ego's own, the left and the right lane (−inf where
    there is none), from the lanes ``beside`` [..., 3, M] of :func:`_lanes_beside`."""
    last_x = torch.where(map_valid.bool(), lane_map[..., 0], torch.full_like(lane_map[..., 0], -math.inf)).amax(-1)
    return torch.where(beside, last_x.unsqueeze(-2), torch.full_like(last_x, -math.inf).unsqueeze(-2)).amax(-1)


def lane_availability(lane_map: torch.Tensor, map_valid: torch.Tensor, ego_status: torch.Tensor) -> torch.Tensor:
    """[..., 3] bool: keep (always), left, right — whether a lane centre lies one :data:`LANE_WIDTH` beside the
    ego's own lane centre, within half a lane, where the map's lanes cross x = 0, and that lane goes on as far
    ahead as the ego's own (within :data:`LANE_END_MARGIN`): an on-ramp that ends is no lane to change into (a
    head that took it to escape a merging car drove off the road at the ramp's end).

    Args:
        lane_map: [..., M, P, 4] the scene's lane polylines (ego frame: x, y, cos, sin). map_valid: [..., M, P].
        ego_status: [..., 6] (lane offset at index 3, m, left +).
    """
    beside = _lanes_beside(lane_map, map_valid, ego_status)
    ends = _lane_ends(lane_map, map_valid, beside)  # [..., 3]
    goes_on = ends[..., 1:] >= ends[..., :1] - LANE_END_MARGIN  # an ego off every lane (own −inf) keeps both
    available = beside[..., 1:, :].any(-1) & goes_on
    return torch.cat([torch.ones_like(available[..., :1]), available], dim=-1)


def lane_reach(lane_map: torch.Tensor, map_valid: torch.Tensor, ego_status: torch.Tensor) -> torch.Tensor:
    """[..., 5] where the lanes go: whether a lane exists left and right of the ego (0/1), then how far ahead the
    ego's own, the left and the right lane reach, as the forward x of their last mapped point over
    :data:`MAP_REACH` (1: it runs past the map; 0: no such lane). An on-ramp beside the ego reads < 1 there: it
    ends, and whoever drives on it must merge before the end. Arguments as :func:`lane_availability`."""
    beside = _lanes_beside(lane_map, map_valid, ego_status)  # [..., 3, M]
    reach = (_lane_ends(lane_map, map_valid, beside) / MAP_REACH).clamp(0.0, 1.0)  # an absent lane's −inf → 0
    return torch.cat([beside[..., 1:, :].any(-1).to(reach.dtype), reach], dim=-1)


def safe_lanes(lane_gaps: torch.Tensor) -> torch.Tensor:
    """[..., 3] bool: keep (always), left, right — whether the target lane's nearest cars ahead and behind leave
    :data:`SAFE_GAP` plus :data:`SAFE_FRONT_TIME` / :data:`SAFE_REAR_TIME` seconds of their closing speed, from
    ``lane_gaps`` [..., 12] (:func:`focalad_rl.lane_relation.side_lane_gaps`: per lane own, left, right and side
    front, rear: gap / GAP_SCALE, closing / RELATIVE_SPEED_SCALE). A car in the ego's blind spot makes that side
    unsafe."""
    gaps = lane_gaps.unflatten(-1, (len(GAP_LANES), 2, 2))  # [..., lane (own, left, right), side, (gap, closing)]
    gap_m, closing = gaps[..., 0] * GAP_SCALE, gaps[..., 1].clamp_min(0.0) * RELATIVE_SPEED_SCALE  # [..., 3, 2]
    needed = SAFE_GAP + closing * closing.new_tensor([SAFE_FRONT_TIME, SAFE_REAR_TIME])
    safe = (gap_m >= needed).all(-1)  # [..., 3]
    return torch.cat([torch.ones_like(safe[..., :1]), safe[..., 1:]], dim=-1)


def unsafe_lanes(lane_available: torch.Tensor, lane_gaps: torch.Tensor) -> torch.Tensor:
    """[..., 3] bool: the side lanes the map offers (``lane_available`` [..., 3]) that :func:`safe_lanes` calls
    unsafe on ``lane_gaps`` [..., 12]; keeping the lane never is."""
    return lane_available.bool() & ~safe_lanes(lane_gaps)


def lane_gaps(scene) -> torch.Tensor:
    """[..., 12] :func:`focalad_rl.lane_relation.side_lane_gaps` of a scene mapping (masks bool or int8)."""
    ego_length = scene["ego_hist"][..., -1, 6]
    return side_lane_gaps(scene["agents"][..., -1, :], scene["agents_valid"][..., -1].bool(), scene["ego_status"],
                          ego_length)


def lane_cut_ins(scene) -> torch.Tensor:
    """[..., 8] :func:`focalad_rl.lane_relation.side_lane_cut_ins` of a scene mapping (masks bool or int8)."""
    return side_lane_cut_ins(scene["agents"][..., -1, :], scene["agents_valid"][..., -1].bool(),
                             scene["ego_status"], scene["ego_hist"][..., -1, 6])


#: what a head may read from the scene besides the backbone's outputs, and how each is computed
SCENE_INPUTS = {LANE_KEY: lambda scene: lane_availability(scene["map"], scene["map_valid"], scene["ego_status"]),
                GAP_KEY: lane_gaps, CUT_IN_KEY: lane_cut_ins,
                REACH_KEY: lambda scene: lane_reach(scene["map"], scene["map_valid"], scene["ego_status"])}


def with_scene_inputs(outputs, scene):
    """``outputs`` (a backbone output mapping, changed in place and returned) with every :data:`SCENE_INPUTS`
    key (the lanes beside the ego, the gaps in them) from ``scene``."""
    for key, compute in SCENE_INPUTS.items():
        outputs[key] = compute(scene)
    return outputs


def segment_basis(dims: Sequence[str], dtype=torch.float32, device=None) -> torch.Tensor:
    """Φ [4, R]: how one unit of each refinement dimension moves the executed segment (x0, y0, x1, y1), m — what
    :func:`refine_plan` does to a plan at rest, so the executed-segment policy and the refinement agree by
    construction."""
    rest = torch.zeros(len(dims), S.PLAN_STEPS, 2, dtype=dtype, device=device)
    moved = refine_plan(rest, torch.eye(len(dims), dtype=dtype, device=device), dims)  # [R, 6, 2]
    return moved[:, :SEGMENT].flatten(-2).T


def executed_waypoints(plan_traj: torch.Tensor, mode: torch.Tensor, refinement: torch.Tensor,
                       dims: Sequence[str], lane: torch.Tensor | None = None) -> torch.Tensor:
    """[..., 12] the env action: mode ``mode`` [...] of plan_traj [..., Kp, 6, 2], refined (and moved to lane
    ``lane`` [...] if given), clamped into the box."""
    index = mode.long()[..., None, None, None].expand(*mode.shape, 1, *plan_traj.shape[-2:])
    chosen = plan_traj.gather(-3, index).squeeze(-3)  # [..., 6, 2]
    refined = refine_plan(chosen, refinement, dims, lane)
    low = refined.new_tensor([X_RANGE[0], Y_RANGE[0]])
    high = refined.new_tensor([X_RANGE[1], Y_RANGE[1]])
    return torch.maximum(torch.minimum(refined, high), low).flatten(-2)


#: the optional scene readings of a head: its flag, the SCENE_INPUTS key it reads and how many numbers that is,
#: in the order they join the head's input (new ones go last, so earlier checkpoints keep their layout)
READ_OPTIONS = (("gap_features", GAP_KEY, NUM_GAP_FEATURES), ("cut_in_features", CUT_IN_KEY, NUM_CUT_IN_FEATURES),
                ("reach_features", REACH_KEY, NUM_REACH_FEATURES))


class LaneQueryGaps(nn.Module):
    """The ``lane_query`` gap net: a :class:`~focalad_rl.model.lane_query.LaneQuery` over every agent's memory row,
    then (gap, closing) per slot. ``forward(memory [..., N, F], present [..., N])`` → [..., 12]."""

    def __init__(self, memory_dim: int, hidden_dim: int):
        super().__init__()
        self.query = LaneQuery(memory_dim, hidden_dim)
        self.out = nn.Linear(hidden_dim, NUM_GAP_FEATURES // NUM_SLOTS)

    def forward(self, memory: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
        return self.out(self.query(memory, present)).flatten(-2)


class PlanRefinement(nn.Module):
    """The refinement policy head.

    Args:
        feature_dim: D of the backbone's features (``FocalAD.feature_dim``).
        plan_modes: Kp, the number of plan modes (the head corrects their logits).
        top_k: the backbone's k (``ModelConfig.top_k``), needed by ``spec.agent_tokens``: the head then also reads
            the top-k agents' tokens and validity (:data:`TOKEN_KEYS`), k · (D + 1) more inputs, and by
            ``spec.agent_motion``: their likeliest motion over the plan's horizon (:data:`MOTION_KEY`), k · 12 more
            (and the validity, if the tokens do not bring it).
        spec: the head's options (:class:`~focalad_rl.model.head_spec.HeadSpec`; default: acceleration only).
            ``refinement`` names the dimensions acted on, in order; ``lane_change`` adds keep / left / right
            (:data:`LANE_OPTIONS`): the categorical is then over Kp × 3 (mode, lane) pairs, index
            ``mode * 3 + lane``, and the inputs need :data:`LANE_KEY`; ``gap_features``, ``cut_in_features`` and
            ``reach_features`` add hand-built readings (:data:`READ_OPTIONS`); ``lane_safety`` masks a change into
            a lane whose gaps are unsafe (:func:`safe_lanes`), a rule beside the learned choice as the ramp mask is.
            ``learned_gaps`` adds a gap net that predicts those gaps from FocalAD's outputs alone
            (:meth:`predicted_gaps`, trained by the update's regression on the batch's true gaps); the head reads
            the prediction detached (PPO does not reshape what it means) after every other input, and a
            ``lane_safety`` mask then reads it instead of the scene's gaps. With ``lane_query`` the gap net is a
            :class:`LaneQueryGaps` over every present agent (:data:`AGENT_KEYS`) instead of an MLP on the head's
            inputs.

    ``forward(plan_traj [..., Kp, 6, 2], plan_logits [..., Kp], *features [..., D] in FEATURE_KEYS order,
    lane_available=[..., 3] or None, topk_tokens=[..., k, D] and topk_valid=[..., k] with agent_tokens,
    topk_motion=[..., k, 12, 2] (and topk_valid) with agent_motion, agent_features=[..., N, D],
    agents_present=[..., N] and agent_motion=[..., N, 12, 2] with lane_query, and one
    keyword per reading the head has: lane_gaps=[..., 12], lane_cut_ins=[..., 8], lane_reach=[..., 5])`` returns (mean [..., R], logits [..., Kp·L], log_std [R]),
    L = 3 with lane changes, else 1.
    """

    def __init__(self, feature_dim: int, plan_modes: int, spec: HeadSpec | None = None, top_k: int = 0):
        super().__init__()
        self.spec = spec = spec if spec is not None else HeadSpec()
        for flag in ("agent_tokens", "agent_motion"):
            if getattr(spec, flag) and top_k < 1:
                raise ValueError(f"PlanRefinement({flag}=True) needs the backbone's top_k >= 1, got {top_k}")
        self.top_k = int(top_k) if spec.agent_tokens else 0
        self.motion_k = int(top_k) if spec.agent_motion else 0
        self.dims = check_dims(spec.refinement)
        self.plan_modes = int(plan_modes)
        self.hidden_dim = int(spec.hidden_dim)
        self.lane_change = bool(spec.lane_change)
        self.lane_change_logit = float(spec.lane_change_logit)
        self.lanes = len(LANE_OPTIONS) if self.lane_change else 1
        self.lane_safety = bool(spec.lane_safety)
        self.readings = tuple((flag, key, size) for flag, key, size in READ_OPTIONS if getattr(spec, flag))
        self.learned_gaps = bool(spec.learned_gaps)
        own = (feature_dim * len(FEATURE_KEYS) + self.plan_modes * S.PLAN_STEPS * 2 + self.top_k * (feature_dim + 1)
               + self.motion_k * (MOTION_READ_STEPS * 2 + (0 if self.top_k else 1)))  # FocalAD's outputs
        inputs = own + sum(size for _, _, size in self.readings) + NUM_GAP_FEATURES * self.learned_gaps
        outputs = len(self.dims) + self.plan_modes + (self.lanes if self.lane_change else 0)
        hidden_dim = self.hidden_dim
        self.lane_query = bool(spec.lane_query)
        if self.lane_query:  # reads every agent FocalAD encodes, nothing of the scene
            self.gap_net = LaneQueryGaps(feature_dim + 2 * QUERY_MOTION_STEPS, hidden_dim)
        elif self.learned_gaps:  # reads what the head reads of FocalAD, nothing of the scene
            self.gap_net = nn.Sequential(nn.Linear(own, hidden_dim), nn.Tanh(), nn.Linear(hidden_dim, hidden_dim),
                                         nn.Tanh(), nn.Linear(hidden_dim, NUM_GAP_FEATURES))
        self.net = nn.Sequential(nn.Linear(inputs, hidden_dim), nn.Tanh(), nn.Linear(hidden_dim, hidden_dim),
                                 nn.Tanh(), nn.Linear(hidden_dim, outputs))
        nn.init.zeros_(self.net[-1].weight)  # start exactly at the pretrained plan and mode choice
        nn.init.zeros_(self.net[-1].bias)
        self.log_std = nn.Parameter(torch.tensor([math.log(s) for s in spec.init_std()]))
        self.register_buffer("segment_basis", segment_basis(self.dims), persistent=False)  # [4, R], fixed by dims
        self.register_buffer("lane_logit_init", torch.tensor([0.0] + [self.lane_change_logit] * (self.lanes - 1)),
                             persistent=False)

    def scene_keys(self) -> tuple[str, ...]:
        """The :data:`SCENE_INPUTS` keys this head reads."""
        keys = (LANE_KEY,) * self.lane_change + tuple(key for _, key, _ in self.readings)
        needs_gaps = self.lane_safety and not self.learned_gaps  # a learned head's mask reads its own prediction
        return keys + (GAP_KEY,) if needs_gaps and GAP_KEY not in keys else keys

    def forward(self, plan_traj: torch.Tensor, plan_logits: torch.Tensor, *features: torch.Tensor,
                lane_available: torch.Tensor | None = None, topk_tokens: torch.Tensor | None = None,
                topk_valid: torch.Tensor | None = None, topk_motion: torch.Tensor | None = None,
                agent_features: torch.Tensor | None = None, agents_present: torch.Tensor | None = None,
                agent_motion: torch.Tensor | None = None, lane_mask: torch.Tensor | None = None,
                **readings: torch.Tensor | None
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        unknown = set(readings) - {key for _, key, _ in READ_OPTIONS}
        if unknown:
            raise TypeError(f"PlanRefinement got unknown inputs {sorted(unknown)}")
        own = self._own_inputs(plan_traj, features, topk_tokens, topk_valid, topk_motion)
        parts = [own[0]]
        for flag, key, _ in self.readings:
            if readings.get(key) is None:
                raise ValueError(f"PlanRefinement({flag}=True) needs {key!r} in its inputs "
                                 "(distribution(outputs, scene) computes it from the scene)")
            parts.append(readings[key].to(own[0].dtype))
        parts += own[1:]
        predicted = None
        if self.learned_gaps:  # read detached: PPO never reshapes what the prediction means
            predicted = self._gaps(own, agent_features, agents_present, agent_motion).detach()
            parts.append(predicted)
        raw = self.net(torch.cat(parts, dim=-1))
        r, kp = len(self.dims), self.plan_modes
        mean, logits = raw[..., :r], plan_logits + raw[..., r:r + kp]
        if self.lane_change:
            if lane_available is None:
                raise ValueError(f"PlanRefinement(lane_change=True) needs {LANE_KEY!r} in its inputs "
                                 "(distribution(outputs, scene) reads it from the scene's map)")
            allowed = lane_available.bool()
            if lane_mask is not None:  # another head's choice of lanes (a prior sharing its policy's support)
                allowed = lane_mask.bool()
            elif self.lane_safety:
                gaps = predicted if self.learned_gaps else readings.get(GAP_KEY)
                if gaps is None:
                    raise ValueError(f"PlanRefinement(lane_safety=True) needs {GAP_KEY!r} in its inputs")
                allowed = allowed & safe_lanes(gaps)
            lane_logits = (self.lane_logit_init + raw[..., r + kp:]).masked_fill(~allowed, _MASKED_LOGIT)
            logits = (logits.unsqueeze(-1) + lane_logits.unsqueeze(-2)).flatten(-2)  # [..., Kp·3], mode-major
        return mean, logits, self.log_std.clamp(*LOG_STD_BOUNDS)

    def _own_inputs(self, plan_traj: torch.Tensor, features: Sequence[torch.Tensor],
                    topk_tokens: torch.Tensor | None, topk_valid: torch.Tensor | None,
                    topk_motion: torch.Tensor | None) -> list[torch.Tensor]:
        """What the head reads of FocalAD's outputs, in input order: [features + plan [..., 4D + 12·Kp], then the
        per-pick readings this head has]; the hand readings go between the two (the layout checkpoints keep)."""
        parts = [torch.cat([*features, (plan_traj / PLAN_SCALE).flatten(-3)], dim=-1)]
        valid = None if topk_valid is None else topk_valid.to(parts[0].dtype)
        if self.top_k:
            if topk_tokens is None or topk_valid is None:
                raise ValueError(f"PlanRefinement(agent_tokens=True) needs {TOKEN_KEYS} in its inputs")
            if topk_tokens.shape[-2] != self.top_k:
                raise ValueError(f"PlanRefinement(agent_tokens=True) was built for top_k={self.top_k}, got "
                                 f"{topk_tokens.shape[-2]} tokens")
            parts += [(topk_tokens * valid.unsqueeze(-1)).flatten(-2), valid]
        if self.motion_k:
            if topk_motion is None or topk_valid is None:
                raise ValueError(f"PlanRefinement(agent_motion=True) needs {MOTION_KEY!r} and 'topk_valid' in its "
                                 "inputs")
            if topk_motion.shape[-3] != self.motion_k:
                raise ValueError(f"PlanRefinement(agent_motion=True) was built for top_k={self.motion_k}, got "
                                 f"{topk_motion.shape[-3]} agents' motion")
            motion = topk_motion[..., :MOTION_READ_STEPS, :] * valid[..., None, None] / PLAN_SCALE
            parts += [motion.flatten(-3)] if self.top_k else [motion.flatten(-3), valid]
        return parts

    def predicted_gaps(self, outputs) -> torch.Tensor:
        """[..., 12] the learned gap reading (``spec.learned_gaps``) at the backbone ``outputs``, in
        :func:`~focalad_rl.lane_relation.side_lane_gaps`' units (gap / GAP_SCALE, closing / RELATIVE_SPEED_SCALE);
        differentiable in the gap net and in whatever of the backbone produced ``outputs``."""
        if not self.learned_gaps:
            raise ValueError("PlanRefinement.predicted_gaps needs a head built with learned_gaps=True")
        if self.lane_query:
            return self._gaps(None, *(outputs[k] for k in AGENT_KEYS))
        picks = (outputs.get(k, None) for k in (*TOKEN_KEYS, MOTION_KEY))
        own = self._own_inputs(outputs["plan_traj"], [outputs[k] for k in FEATURE_KEYS], *picks)
        return self._gaps(own, None, None, None)

    def _gaps(self, own: list[torch.Tensor] | None, agent_features: torch.Tensor | None,
              agents_present: torch.Tensor | None, agent_motion: torch.Tensor | None) -> torch.Tensor:
        """[..., 12] the gap net's reading: of the head's own inputs, or (lane_query) of every agent."""
        if not self.lane_query:
            return self.gap_net(torch.cat(own, dim=-1))
        if agent_features is None or agents_present is None or agent_motion is None:
            raise ValueError(f"PlanRefinement(lane_query=True) needs {AGENT_KEYS} in its inputs")
        positions = agent_motion[..., :QUERY_MOTION_STEPS, :].flatten(-2) / PLAN_SCALE
        return self.gap_net(torch.cat([agent_features, positions], dim=-1), agents_present)

    def distribution(self, outputs, scene=None, lane_mask: torch.Tensor | None = None
                     ) -> ExecutedPlanDistribution | ExecutedSegmentDistribution:
        """The policy at the backbone ``outputs`` (a mapping with plan_traj, plan_logits, FEATURE_KEYS and the
        :meth:`scene_keys` this head reads, or else the ``scene`` they are computed from; a head that reads none
        never touches the scene): over the refinement (``spec.action`` refinement) or over the executed segment
        (executed). ``lane_mask`` [..., 3] bool (a lane-change head): offer exactly these lanes instead of the
        ones the map and this head's mask allow (:func:`allowed_lanes` of another policy)."""
        extra = {} if lane_mask is None else {"lane_mask": lane_mask}
        for key in self.scene_keys():
            extra[key] = outputs[key] if key in outputs else (None if scene is None else SCENE_INPUTS[key](scene))
        if self.top_k:
            extra.update({k: outputs[k] for k in TOKEN_KEYS})
        if self.motion_k:
            extra.update({MOTION_KEY: outputs[MOTION_KEY], "topk_valid": outputs["topk_valid"]})
        if self.lane_query:
            extra.update({k: outputs[k] for k in AGENT_KEYS})
        plan_traj = outputs["plan_traj"]
        mean, logits, log_std = self(plan_traj, outputs["plan_logits"], *(outputs[k] for k in FEATURE_KEYS), **extra)
        if self.spec.action == "executed":
            return ExecutedSegmentDistribution(logits, self.mean_plans(plan_traj, mean), log_std,
                                               self.segment_basis,
                                               self.spec.segment_std)
        low, high = refinement_bounds(self.dims)
        return ExecutedPlanDistribution(logits, mean, log_std, low, high)

    def mean_plans(self, plan_traj: torch.Tensor, mean: torch.Tensor) -> torch.Tensor:
        """[..., Kp·L, 6, 2] every (mode, lane) choice's plan, refined by ``mean`` [..., R] (mode-major, as the
        logits), from plan_traj [..., Kp, 6, 2]."""
        if not self.lane_change:
            return refine_plan(plan_traj, mean.unsqueeze(-2), self.dims)
        lanes = torch.arange(self.lanes, device=plan_traj.device).expand(self.plan_modes, self.lanes)
        plans = plan_traj.unsqueeze(-3).expand(*plan_traj.shape[:-2], self.lanes, *plan_traj.shape[-2:])
        return refine_plan(plans, mean[..., None, None, :], self.dims, lanes).flatten(-4, -3)

    def action(self, dist, plan_traj: torch.Tensor, choice: torch.Tensor) -> torch.Tensor:
        """[..., 12] the env action for ``choice`` drawn from ``dist`` (this head's distribution at plan_traj
        [..., Kp, 6, 2])."""
        if isinstance(dist, ExecutedSegmentDistribution):
            return dist.waypoints(choice)
        return self.waypoints(plan_traj, choice)

    def split_choice(self, choice: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor]:
        """(plan mode [...], lane [...] or None, refinement [..., R]) of ``choice`` [..., 1 + R]."""
        index = choice[..., 0].round().long()
        if not self.lane_change:
            return index, None, choice[..., 1:]
        return index // self.lanes, index % self.lanes, choice[..., 1:]

    def waypoints(self, plan_traj: torch.Tensor, choice: torch.Tensor) -> torch.Tensor:
        """[..., 12] the env action for ``choice`` [..., 1 + R] (mode, refinement) of plan_traj [..., Kp, 6, 2]."""
        mode, lane, refinement = self.split_choice(choice)
        return executed_waypoints(plan_traj, mode, refinement, self.dims, lane)
