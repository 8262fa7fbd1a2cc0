"""Metrics as small pure functions of numpy arrays (torch tensors accepted).

Open loop: :mod:`.planning` (L2 / collision at 1-3 s, SparseDrive protocol, "stp3" and "uniad" conventions),
:mod:`.motion` (minADE, minFDE, MR, EPA) on :mod:`.boxes` and :mod:`.matching`. Closed loop:
:mod:`.episode_metrics` (episode records → per-scenario table), :mod:`.intervals` (Wilson), :mod:`.comfort`,
:mod:`.degradation` (failure under a shifted condition against unshifted, on the same seeds).
:mod:`.table` prints them like the paper's tables. Rates are fractions everywhere except in printed tables.
"""

from focalad_rl.metrics.boxes import box_corners, boxes_intersect
from focalad_rl.metrics.comfort import comfort_fraction, comfortable_steps, trajectory_kinematics
from focalad_rl.metrics.degradation import shift_degradation
from focalad_rl.metrics.episode_metrics import (
    INFRACTION_PENALTIES,
    EpisodeRecord,
    closed_loop_summary,
    closed_loop_table,
    collision_increase_factor,
    driving_score,
    efficiency,
    rate_with_interval,
    route_completion,
    scenario_abilities,
)
from focalad_rl.metrics.intervals import wilson_interval
from focalad_rl.metrics.matching import greedy_match, greedy_match_batch
from focalad_rl.metrics.motion import (
    MotionSums,
    epa,
    motion_errors,
    motion_metrics,
    motion_sums,
    scene_motion_sums,
)
from focalad_rl.metrics.planning import (
    PlanningSums,
    ego_boxes,
    planning_errors,
    planning_metrics,
    planning_sums,
    trajectory_collisions,
    yaw_from_trajectory,
)
from focalad_rl.metrics.table import (
    format_closed_loop_table,
    format_motion_table,
    format_planning_table,
    format_shift_table,
)

__all__ = [
    "INFRACTION_PENALTIES", "EpisodeRecord", "MotionSums", "PlanningSums", "box_corners", "boxes_intersect",
    "closed_loop_summary", "closed_loop_table", "collision_increase_factor", "comfort_fraction",
    "comfortable_steps", "driving_score", "efficiency", "ego_boxes", "epa", "format_closed_loop_table",
    "format_motion_table", "format_planning_table", "format_shift_table", "greedy_match", "greedy_match_batch",
    "motion_errors", "motion_metrics", "motion_sums", "planning_errors", "planning_metrics", "planning_sums",
    "rate_with_interval", "route_completion", "scenario_abilities", "scene_motion_sums", "shift_degradation",
    "trajectory_collisions", "trajectory_kinematics", "wilson_interval", "yaw_from_trajectory",
]
