"""Training samples of one expert episode: agent and ego futures from the ground-truth log, and criticality.

One sample per ego decision step k (time t_k = 0.5 k s). Everything is in the ego frame at t_k
(:func:`focalad_rl.scene.world_to_ego`); headings are relative to the ego's heading at t_k.

- ``agents_future`` [N, 12, 5]: the agent in each observation slot at t_k + 0.5 j, j = 1..12: x, y (m),
  heading (rad), length, width (m). Invalid (zeros, mask false) for empty slots, frames where the vehicle is not
  in the log (it left the simulated window, or the episode ended), and frames after its first crashed frame.
- ``ego_future`` [6, 3]: the ego at t_k + 0.5 j, j = 1..6: x, y, heading, with the same validity rule.
- ``critical`` [N] in [0, 1]: how close the agent's real future comes to the ego's real future (both from the
  log, frames t_k .. t_k + 6 s, where both are valid)::

      gap_long = max(0, |x_a - x_e| - (l_a + l_e) / 2)        # bumper-to-bumper gap along the ego's x, m
      gap_lat  = max(0, |y_a - y_e| - (w_a + w_e) / 2)        # side-to-side gap along the ego's y, m
      scale    = 2 s * max(v_ego, 5 m/s)                      # v_ego: ego speed at t_k; a 2 s time gap
      closeness = max(0, 1 - hypot(gap_long / scale, gap_lat / 2 m))
      critical  = max over the frames of closeness            # 0 when never valid together

  So the longitudinal part is a time gap: at 25 m/s a car 1 s (25 m) ahead or behind in the ego's lane scores
  0.5, a normal 1.5 s following distance 0.25, 2 s or more 0. Boxes are axis-aligned in the decision-time ego
  frame: on these straight highways headings stay within a few degrees of the ego's, so that is close to the
  exact rotated-box gap. The 2 m lateral scale makes a car centred in the next lane (side gap ~2 m) score 0
  however near, while one that closes to 1 m sideways alongside scores 0.5, the threshold ``losses/score.py``
  uses for "critical". Touching boxes (a collision) score 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from focalad_rl import scene as S
from focalad_rl.episode_log import HEADING, LENGTH, WIDTH, EpisodeLog, X, Y

CRITICAL_TIME_GAP = 2.0  # s of bumper-to-bumper time gap (at the ego's speed) where closeness reaches 0
CRITICAL_MIN_SPEED = 5.0  # m/s floor of that speed, so a stopped ego still has a 10 m scale
CRITICAL_LATERAL = 2.0  # m of side gap at which closeness reaches 0
BOX_COLUMNS = (X, Y, HEADING, LENGTH, WIDTH)  # the future features, in world units before conversion


@dataclass
class Tracks:
    """Every vehicle of an episode, indexed densely by stable id (ids are 0, 1, 2, ... in creation order).

    Attributes:
        times: [T] s of each logged frame (negative during warm-up).
        boxes: [I, T, 5] world x, y (m), heading (rad), length, width (m); zeros where absent.
        valid: [I, T] bool: present in the frame and not after the vehicle's first crashed frame.
        ego_id: the ego's id (row 0 of every snapshot).
    """

    times: np.ndarray
    boxes: np.ndarray
    valid: np.ndarray
    ego_id: int

    def frame_of(self, time: float) -> int:
        """Index of the logged frame at ``time`` s; ``KeyError`` if none."""
        frame = int(np.argmin(np.abs(self.times - time)))
        if abs(self.times[frame] - time) > 1e-6:
            raise KeyError(f"no logged frame at t = {time} s")
        return frame


def episode_tracks(log: EpisodeLog) -> Tracks:
    """Dense per-id tracks of ``log`` (see :class:`Tracks`)."""
    snaps = log.snapshots
    count = max(int(s.ids.max()) for s in snaps) + 1
    boxes = np.zeros((count, len(snaps), len(BOX_COLUMNS)), dtype=np.float64)
    present = np.zeros((count, len(snaps)), dtype=bool)
    crashed = np.zeros((count, len(snaps)), dtype=bool)
    for f, snap in enumerate(snaps):
        boxes[snap.ids, f] = snap.states[:, BOX_COLUMNS]
        present[snap.ids, f] = True
        crashed[snap.ids, f] = snap.crashed
    # a frame is "after the crash" once any earlier frame was crashed; the crash frame itself stays valid
    crashed_before = np.zeros_like(crashed)
    crashed_before[:, 1:] = np.logical_or.accumulate(crashed, axis=1)[:, :-1]
    return Tracks(times=np.array([s.time for s in snaps]), boxes=boxes, valid=present & ~crashed_before,
                  ego_id=int(snaps[0].ids[0]))


def future_boxes(tracks: Tracks, ids: np.ndarray, frame: int, steps: int, ego_xy: np.ndarray,
                 ego_heading: float, include_current: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Boxes of vehicles ``ids`` over the ``steps`` frames after ``frame``, in that frame's ego frame.

    Args:
        ids: [K] int stable ids; -1 marks an empty slot (always invalid).
        include_current: start at ``frame`` itself (steps + 1 frames) instead of ``frame + 1``.

    Returns:
        (boxes [K, F, 5]: x, y, heading relative to the ego, length, width; valid [K, F] bool), F = steps
        (+ 1 with ``include_current``); invalid entries are zero.
    """
    first = frame if include_current else frame + 1
    frames = np.arange(first, frame + steps + 1)
    inside = frames < tracks.times.shape[0]
    ids = np.asarray(ids, dtype=np.int64)
    known = (ids >= 0) & (ids < tracks.boxes.shape[0])
    rows = np.where(known, ids, 0)
    cols = np.where(inside, frames, 0)
    world = tracks.boxes[rows[:, None], cols[None, :]]  # [K, F, 5]
    valid = tracks.valid[rows[:, None], cols[None, :]] & known[:, None] & inside[None, :]
    xy, heading = S.world_to_ego(world[..., 0:2], world[..., 2], ego_xy, ego_heading)
    out = np.concatenate([xy, heading[..., None], world[..., 3:5]], axis=-1)
    out[~valid] = 0.0
    return out, valid


def criticality(agent_boxes: np.ndarray, agent_valid: np.ndarray, ego_boxes: np.ndarray,
                ego_valid: np.ndarray, ego_speed: float) -> np.ndarray:
    """Criticality labels (formula in the module docstring).

    Args:
        agent_boxes: [N, F, 5] ego-frame x, y, heading, length, width of each agent per frame.
        agent_valid: [N, F] bool.
        ego_boxes: [F, 5] the ego's boxes over the same frames.
        ego_valid: [F] bool.
        ego_speed: m/s at the decision time (sets the longitudinal scale).

    Returns:
        [N] float64 in [0, 1].
    """
    ego = ego_boxes[None]
    gap_long = np.abs(agent_boxes[..., 0] - ego[..., 0]) - (agent_boxes[..., 3] + ego[..., 3]) / 2
    gap_lat = np.abs(agent_boxes[..., 1] - ego[..., 1]) - (agent_boxes[..., 4] + ego[..., 4]) / 2
    scale = CRITICAL_TIME_GAP * max(float(ego_speed), CRITICAL_MIN_SPEED)
    distance = np.hypot(np.maximum(gap_long, 0.0) / scale, np.maximum(gap_lat, 0.0) / CRITICAL_LATERAL)
    closeness = np.clip(1.0 - distance, 0.0, 1.0)
    closeness[~(agent_valid & ego_valid[None, :])] = 0.0
    return closeness.max(axis=1) if closeness.shape[1] else np.zeros(closeness.shape[0])


def episode_samples(observations: list[dict[str, np.ndarray]], slot_ids: list[np.ndarray], log: EpisodeLog,
                    *, steps: int, scenario: int, seed: int, episode: int) -> dict[str, np.ndarray]:
    """The samples of the first ``steps`` decision steps of one episode (fewer if it ended earlier).

    Steps whose 3 s ego future overlaps an expert lapse (``log.lapses``) are left out: there the logged future
    is the perturbation, not the expert. Steps right after a lapse stay, with the lapse in their history.

    Args:
        observations: per decision step k (t = 0.5 k s), the env's scene observation dict.
        slot_ids: per decision step, [N] int64 stable id of each agent slot (-1 empty): ``info["agent_ids"]``.
        log: the episode's ground truth (the env's ``ground_truth`` after the last step).
        steps: how many leading decision steps to turn into samples.
        scenario, seed, episode: copied into ``meta``.

    Returns:
        Flat dict of numpy arrays with leading dim K (samples): the contract's observation and data keys, and
        ``meta/scenario``, ``meta/seed``, ``meta/episode``, ``meta/step``, ``meta/adversary`` (int64).
    """
    tracks = episode_tracks(log)
    count = min(steps, len(observations))
    out: dict[str, list[np.ndarray]] = {key: [] for key in S.SCENE_FIELDS}
    out.update({f"meta/{key}": [] for key in S.META_KEYS})
    ego = np.array([tracks.ego_id])
    kept = [k for k in range(count) if not _future_in_lapse(k * S.POLICY_DT, log.lapses)]
    for k in kept:
        frame = tracks.frame_of(k * S.POLICY_DT)
        ego_xy = tracks.boxes[tracks.ego_id, frame, 0:2]
        ego_heading = float(tracks.boxes[tracks.ego_id, frame, 2])
        ids = np.asarray(slot_ids[k], dtype=np.int64)
        agent_now, agent_now_valid = future_boxes(tracks, ids, frame, S.MOTION_STEPS, ego_xy, ego_heading,
                                                  include_current=True)
        ego_now, ego_now_valid = future_boxes(tracks, ego, frame, S.MOTION_STEPS, ego_xy, ego_heading,
                                              include_current=True)
        obs = observations[k]
        for key in S.OBSERVATION_KEYS:
            out[key].append(np.asarray(obs[key]))
        out["agents_future"].append(agent_now[:, 1:])
        out["agents_future_valid"].append(agent_now_valid[:, 1:])
        out["ego_future"].append(ego_now[0, 1:S.PLAN_STEPS + 1, 0:3])
        out["ego_future_valid"].append(ego_now_valid[0, 1:S.PLAN_STEPS + 1])
        speed = float(obs["ego_status"][0])
        out["critical"].append(criticality(agent_now, agent_now_valid, ego_now[0], ego_now_valid[0], speed))
        adversary = np.flatnonzero((ids == log.adversary_id) & (log.adversary_id >= 0))
        out["meta/scenario"].append(np.int64(scenario))
        out["meta/seed"].append(np.int64(seed))
        out["meta/episode"].append(np.int64(episode))
        out["meta/step"].append(np.int64(k))
        out["meta/adversary"].append(np.int64(adversary[0] if adversary.size else -1))
    return {key: _stack(key, values, len(kept)) for key, values in out.items()}


def _future_in_lapse(time: float, lapses: list[dict]) -> bool:
    """Whether the 3 s ego future after ``time`` (s) overlaps an expert lapse: its label is not the expert's."""
    horizon = time + S.PLAN_STEPS * S.POLICY_DT
    return any(lapse["start"] < horizon - 1e-9 and lapse["end"] > time + 1e-9 for lapse in lapses)


def _stack(key: str, values: list[np.ndarray], count: int) -> np.ndarray:
    """Stack per-step values with the contract's dtype (float32 / bool / int64 for meta)."""
    if key.startswith("meta/"):
        return np.asarray(values, dtype=np.int64).reshape(count)
    field = S.SCENE_FIELDS[key]
    dtype = bool if field.kind == "bool" else np.float32
    if not values:
        return np.zeros((0, *field.shape), dtype=dtype)
    return np.stack(values).astype(dtype)
