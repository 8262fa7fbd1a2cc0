"""What FocalAD saw and planned, drawn on an ego-view frame: the ego plan, each agent's most likely predicted
motion, and ELAI's top-k links, numbered by rank, with their α weights.

The model works in the decision-time ego frame (x forward, y left, m); the frame is drawn in highway-env's world
frame. :func:`step_evidence` keeps the ego-frame outputs plus the ego's world pose, and :func:`draw_evidence`
converts with :func:`focalad_rl.scene.ego_to_world`, then the canvas's world → pixel map
(:class:`focalad_rl.envs.render.EgoCanvas`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from focalad_rl.envs.render import PLAN_COLOR, EgoCanvas, font
from focalad_rl.scene import ego_to_world

MOTION_COLOR = (170, 110, 215)  # light purple: the motions are context, the plan and links the subject
MOTION_STEPS = 6  # draw the first 3 s of each 6 s motion, the plan's horizon (longer lines fill the lanes)
LINK_COLOR = (245, 180, 0)
LINK_OUTLINE = (110, 70, 0)  # a dark rim keeps the amber link visible on the light road
LEGEND = ("blue: ego plan (3 s)  ·  purple: each agent's predicted motion (top mode, first 3 s)  ·  amber: ELAI "
          "top-k link, numbered by rank, width ∝ α (a badge on the edge: the car is out of view that way)  ·  "
          "green: ego, red: adversary, orange: the cars that set the trap, grey-blue: traffic; a red cross: "
          "crashed")


@dataclass(frozen=True)
class StepEvidence:
    """One decision's model outputs, ego frame, plus where the ego was in the world.

    Attributes:
        ego_xy: [2] ego world position at the decision, m; ego_heading: its world heading, rad.
        plan: [6, 2] waypoints of the argmax plan mode, ego frame, m (t = 0.5 … 3 s).
        agent_xy: [N, 2] current agent positions, ego frame, m; agent_present: [N] bool (present now).
        motion: [N, 12, 2] each agent's most likely motion mode (argmax motion_logits), ego frame, m.
        links: ((agent slot, α), …) ELAI's valid top-k picks, best first; empty for the no-ELAI baseline.
    """

    ego_xy: np.ndarray
    ego_heading: float
    plan: np.ndarray
    agent_xy: np.ndarray
    agent_present: np.ndarray
    motion: np.ndarray
    links: tuple[tuple[int, float], ...]


@dataclass(frozen=True)
class DrawnLink:
    """One top-k link as drawn: its rank (1 = best), α, the role of the vehicle it points at, and where that
    vehicle is: ``ahead_m`` along the ego's heading (negative: behind), m."""

    rank: int
    alpha: float
    role: str
    ahead_m: float


def step_evidence(obs: dict[str, np.ndarray], output, ego_xy: np.ndarray, ego_heading: float) -> StepEvidence:
    """Pick what to draw from one unbatched FocalAD output TensorDict (batch [1]) for observation ``obs``."""
    plan_mode = int(output["plan_logits"][0].argmax())
    motion_mode = output["motion_logits"][0].argmax(-1)  # [N]
    motion = output["motion_traj"][0, np.arange(motion_mode.shape[0]), motion_mode]  # [N, 12, 2]
    links = tuple((int(i), float(a)) for i, a, v in zip(output["topk_index"][0], output["alpha"][0],
                                                        output["topk_valid"][0]) if bool(v))
    return StepEvidence(ego_xy=np.asarray(ego_xy, dtype=np.float64), ego_heading=float(ego_heading),
                        plan=output["plan_traj"][0, plan_mode].numpy().astype(np.float64),
                        agent_xy=np.asarray(obs["agents"][:, -1, :2], dtype=np.float64),
                        agent_present=np.asarray(obs["agents_valid"][:, -1]).astype(bool),
                        motion=motion.numpy().astype(np.float64), links=links)


def draw_evidence(canvas: EgoCanvas, evidence: StepEvidence) -> list[DrawnLink]:
    """Draw the motions, the ELAI links (rank badges) and the plan on ``canvas``; return the links drawn.

    Line widths are in output pixels times ``canvas.unit``: motions 1.5 px, plan 3 px, a link 2 + 6α px.
    """
    u = canvas.unit

    def world(points_ego: np.ndarray) -> list[tuple[float, float]]:
        return canvas.pixels(ego_to_world(points_ego, evidence.ego_xy, evidence.ego_heading))

    for slot in np.flatnonzero(evidence.agent_present):
        path = world(np.concatenate([evidence.agent_xy[slot:slot + 1], evidence.motion[slot, :MOTION_STEPS]]))
        canvas.draw.line(path, fill=MOTION_COLOR, width=max(1, round(1.5 * u)), joint="curve")
    ego_px = world(np.zeros((1, 2)))[0]
    targets = [world(evidence.agent_xy[slot:slot + 1])[0] for slot, _ in evidence.links]
    for (slot, alpha), target in zip(evidence.links, targets):
        width = round((2 + 6 * alpha) * u)
        canvas.draw.line([ego_px, target], fill=LINK_OUTLINE, width=width + 2 * u)
        canvas.draw.line([ego_px, target], fill=LINK_COLOR, width=width)
    plan = world(np.concatenate([np.zeros((1, 2)), evidence.plan]))
    canvas.draw.line(plan, fill=PLAN_COLOR, width=3 * u, joint="curve")
    for px, py in plan[1:]:
        canvas.draw.ellipse([px - 3 * u, py - 3 * u, px + 3 * u, py + 3 * u], fill=PLAN_COLOR)
    drawn = []
    badge_font = font(11 * u)
    r = 8 * u
    for rank, ((slot, alpha), (tx, ty)) in enumerate(zip(evidence.links, targets), start=1):
        bx, by = tx + 1.9 * canvas.scale, ty - 1.6 * canvas.scale  # beside the car's front corner, not on it
        # a car out of view keeps its badge on the edge it lies beyond
        bx = min(max(bx, r + u), canvas.image.width - r - u)
        by = min(max(by, r + u), canvas.image.height - r - u)
        canvas.draw.ellipse([bx - r, by - r, bx + r, by + r], fill=(255, 255, 255), outline=LINK_OUTLINE, width=2 * u)
        canvas.draw.text((bx, by), str(rank), fill=(0, 0, 0), font=badge_font, anchor="mm")
        world_xy = ego_to_world(evidence.agent_xy[slot:slot + 1], evidence.ego_xy, evidence.ego_heading)[0]
        drawn.append(DrawnLink(rank, alpha, _role_at(canvas, world_xy), float(evidence.agent_xy[slot, 0])))
    return drawn


def _role_at(canvas: EgoCanvas, world_xy: np.ndarray) -> str:
    """The role of the drawn vehicle nearest ``world_xy`` (within 2 m, else "?"): which car ELAI picked."""
    if not canvas.vehicles:
        return "?"
    distances = [float(np.hypot(*(xy - world_xy))) for xy, _, _ in canvas.vehicles]
    best = int(np.argmin(distances))
    return canvas.vehicles[best][1] if distances[best] < 2.0 else "?"
