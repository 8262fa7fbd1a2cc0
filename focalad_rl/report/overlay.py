"""What FocalAD saw and planned, drawn on a rendered frame: the ego plan, each agent's most likely predicted
motion, and ELAI's top-k links with their α weights.

The model works in the decision-time ego frame (x forward, y left, m); the viewer draws highway-env's world
frame. :func:`step_evidence` keeps the ego-frame outputs plus the ego's world pose, and :func:`draw_evidence`
converts with :func:`focalad_rl.scene.ego_to_world`, then the viewer's ``sim_surface.pos2pix`` (world m →
pixel), which is only valid right after the frame it belongs to was rendered (the viewer re-centres on the
ego).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from focalad_rl.envs.render import PLAN_COLOR
from focalad_rl.scene import ego_to_world

MOTION_COLOR = (150, 60, 200)
LINK_COLOR = (245, 190, 0)
LABEL_BACKGROUND = (255, 255, 255)
LABEL_COLOR = (0, 0, 0)
# the default PIL font has no Greek glyphs, so the label spells alpha as "a"
LEGEND = ("blue: ego plan | purple: predicted motion (top mode) | amber: ELAI top-k link, label a = alpha, "
          "width ~ a")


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


def draw_evidence(frame: np.ndarray, pos2pix: Callable[[float, float], tuple[int, int]],
                  evidence: StepEvidence, caption: str = "") -> np.ndarray:
    """``frame`` [H, W, 3] uint8 with the motions, ELAI links (labelled α), plan, a caption and the legend."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)

    def pixels(points_ego: np.ndarray) -> list[tuple[int, int]]:
        world = ego_to_world(points_ego, evidence.ego_xy, evidence.ego_heading)
        return [tuple(round(c) for c in pos2pix(float(x), float(y))) for x, y in world]

    for slot in np.flatnonzero(evidence.agent_present):
        path = pixels(np.concatenate([evidence.agent_xy[slot:slot + 1], evidence.motion[slot]]))
        draw.line(path, fill=MOTION_COLOR, width=1)
    ego_px = pixels(np.zeros((1, 2)))[0]
    for slot, alpha in evidence.links:
        target = pixels(evidence.agent_xy[slot:slot + 1])[0]
        draw.line([ego_px, target], fill=LINK_COLOR, width=1 + round(6 * alpha))
        _label(draw, target, f"a={alpha:.2f}")
    plan = pixels(np.concatenate([np.zeros((1, 2)), evidence.plan]))
    draw.line(plan, fill=PLAN_COLOR, width=2)
    for px, py in plan[1:]:
        draw.ellipse([px - 2, py - 2, px + 2, py + 2], fill=PLAN_COLOR)
    if caption:
        _label(draw, (4, 4), caption, anchor_top_left=True)
    _label(draw, (4, image.height - 14), LEGEND, anchor_top_left=True)
    return np.asarray(image)


def _label(draw, xy: tuple[int, int], text: str, anchor_top_left: bool = False) -> None:
    x, y = xy if anchor_top_left else (xy[0] + 4, xy[1] - 14)  # beside the agent, not on top of it
    box = draw.textbbox((x, y), text)
    draw.rectangle([box[0] - 1, box[1] - 1, box[2] + 1, box[3] + 1], fill=LABEL_BACKGROUND)
    draw.text((x, y), text, fill=LABEL_COLOR)
