"""The escape rule: the pretrained FocalAD plan plus a scripted lane change, a PPO-free reference.

It drives the backbone's argmax plan mode (a fine-tuned checkpoint's refinement head is not used) and, when a car
closes fast, moves that plan one lane over, exactly as a lane-changing refinement head would
(:func:`focalad_rl.model.refinement.executed_waypoints` with ``lane``). Every decision (2 Hz), from the scene alone:

1. the gaps (:func:`~focalad_rl.model.refinement.lane_gaps`, i.e. :func:`focalad_rl.lane_relation.side_lane_gaps`):
   nearest car ahead and behind in the ego's lane and in each next lane, bumper gap and closing speed;
2. the time to collision of the ego-lane car ahead (ego faster) and behind (it faster): gap / closing speed, s;
3. a side lane is a candidate when it exists and goes on (:func:`~focalad_rl.model.refinement.lane_availability`)
   and its gaps are safe (:func:`~focalad_rl.model.refinement.safe_lanes`);
4. when either TTC is below ``ttc`` seconds and a candidate exists, change into it (of two, the one with the
   larger gap ahead), else follow the plan.

A change is held like a real one: the same side is chosen on the following decisions until the ego crosses into
the target lane (its lane offset jumps by more than half a lane), for at most ``hold`` decisions, and it is
abandoned as soon as the target lane stops being available and safe (a new change may start at the next
decision). After a change arrives or runs out of time no new one starts for ``hold`` decisions, so the rule does
not swerve back and forth.

Thresholds (``ttc``, ``hold``) were chosen on the validation block (experiments/escape_rule/README.md).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from focalad_rl import scene as S
from focalad_rl.action import trajectory_space
from focalad_rl.checkpoint import check_finite_outputs, load_checkpoint
from focalad_rl.lane_relation import GAP_LANES, GAP_SCALE, RELATIVE_SPEED_SCALE
from focalad_rl.model.refinement import (
    LANE_OPTIONS,
    LANE_WIDTH,
    executed_waypoints,
    lane_availability,
    lane_gaps,
    safe_lanes,
)
from focalad_rl.process_setup import resolve_device

DEFAULT_CHECKPOINT = "pretrained/focalad-highway"
DEFAULT_TTC = 6.0  # s (the validation sweep, experiments/escape_rule/README.md)
DEFAULT_HOLD = 4  # decisions (2 s: the refinement's lane-change blend time)
_OFFSET = S.EGO_STATUS_NAMES.index("lane_offset")
_KEEP = LANE_OPTIONS.index("keep")


def ego_lane_ttc(gaps: torch.Tensor) -> tuple[float, float]:
    """(TTC to the ego-lane car ahead, TTC of the ego-lane car behind), s; ``inf`` when that gap opens or the
    side is empty. ``gaps``: [12] of :func:`focalad_rl.lane_relation.side_lane_gaps` (own lane first)."""
    own = gaps.unflatten(-1, (len(GAP_LANES), 2, 2))[0]  # [side (front, rear), (gap, closing)]
    out = []
    for side in range(2):
        gap_m, closing = float(own[side, 0]) * GAP_SCALE, float(own[side, 1]) * RELATIVE_SPEED_SCALE
        out.append(gap_m / closing if closing > 0 else float("inf"))
    return out[0], out[1]


class EscapeRulePolicy:
    """The pretrained plan plus a scripted lane change (see the module docstring).

    Args:
        checkpoint: FocalAD checkpoint directory whose argmax plan mode is driven.
        ttc: s; a change starts when the ego-lane car ahead or behind would collide within this time.
        hold: decisions a change is held at most, and the pause after it.
        name: row label.
        device: where the network acts ("cpu", "cuda" or "auto"), resolved where the model loads.
        threads: torch CPU threads while acting (1: the pool already runs one episode per core).
    """

    def __init__(self, checkpoint: str | Path = DEFAULT_CHECKPOINT, ttc: float = DEFAULT_TTC,
                 hold: int = DEFAULT_HOLD, name: str = "escape-rule", device: str = "cpu",
                 threads: int = 1):
        if not ttc > 0 or hold < 1:
            raise ValueError(f"escape-rule: ttc = {ttc} s must be > 0 and hold = {hold} decisions at least 1")
        self.name = name
        self.env_config: dict[str, Any] = {}
        self.ttc = float(ttc)
        self.hold = int(hold)
        self.checkpoint = str(checkpoint)
        self.device = device
        self.threads = threads
        self._model = None  # loaded on first use: the spawn pool ships a path, not weights
        self.reset()

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_model": None}

    @property
    def model(self):
        """The checkpoint's FocalAD backbone (its refinement head, if any, is not read)."""
        if self._model is None:
            torch.set_num_threads(self.threads)
            self._model, _, _ = load_checkpoint(self.checkpoint, map_location=resolve_device(self.device))
        return self._model

    def reset(self) -> None:
        """Forget the change in progress: call at every episode start (the closed-loop evaluator does)."""
        self._lane = _KEEP  # the change in progress (index into LANE_OPTIONS)
        self._held = 0  # decisions the current change has been held
        self._pause = 0  # decisions left before a new change may start
        self._offset: float | None = None  # the ego's lane offset at the last decision, m

    def decide(self, scene) -> int:
        """The lane (index into :data:`~focalad_rl.model.refinement.LANE_OPTIONS`) for this decision, updating
        the change in progress. ``scene``: one unbatched contract scene (mapping of tensors)."""
        offset = float(scene["ego_status"][_OFFSET])
        crossed = self._offset is not None and abs(offset - self._offset) > LANE_WIDTH / 2
        self._offset = offset
        gaps = lane_gaps(scene)
        allowed = lane_availability(scene["map"], scene["map_valid"], scene["ego_status"]) & safe_lanes(gaps)
        if self._lane != _KEEP:
            if crossed or self._held >= self.hold:
                self._lane, self._pause = _KEEP, self.hold  # arrived or held long enough: settle first
            elif not bool(allowed[self._lane]):
                self._lane = _KEEP  # the target lane closed: back to the plan, free to try again
            else:
                self._held += 1
                return self._lane
        if self._pause > 0:
            self._pause -= 1
            return _KEEP
        if min(ego_lane_ttc(gaps)) >= self.ttc:
            return _KEEP
        sides = [k for k in range(1, len(LANE_OPTIONS)) if bool(allowed[k])]
        if not sides:
            return _KEEP
        front_gap = gaps.unflatten(-1, (len(GAP_LANES), 2, 2))[:, 0, 0]  # [lane] gap ahead / GAP_SCALE
        self._lane = max(sides, key=lambda k: float(front_gap[k]))
        self._held = 1
        return self._lane

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        scene = S.scene_from_observation(obs)
        lane = self.decide(scene)
        model = self.model
        batch = scene.unsqueeze(0).to(next(model.parameters()).device)
        with torch.no_grad():
            out = model(batch)
            check_finite_outputs(out, ("plan_traj", "plan_logits"), f"{self.checkpoint} (escape rule)")
            mode = out["plan_logits"].argmax(-1)  # [1]
            waypoints = executed_waypoints(out["plan_traj"], mode, out["plan_traj"].new_zeros(1, 0), (),
                                           torch.tensor([lane], device=mode.device))
        box = trajectory_space()
        return np.clip(waypoints[0].cpu().numpy(), box.low, box.high).astype(np.float32)
