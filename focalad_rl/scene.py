"""The scene contract: the one type that envs, data, model and metrics share.

A scene is a :class:`tensordict.TensorDict` describing the world at one ego decision time, in the **ego frame**:
origin at the ego's centre, x forward, y to the left, angles counter-clockwise from x. Units: metres, seconds,
m/s, radians. highway-env's world frame has y pointing to the right-hand lanes; :func:`world_to_ego` is the one
place that converts.

Timing (the nuScenes/SparseDrive cadence, so the paper's metric horizons carry over): the policy decides at 2 Hz
(``POLICY_DT`` = 0.5 s), the simulator runs at 10 Hz, history has 4 frames 0.5 s apart including the current one,
the ego plan covers 6 steps (3 s) and agent motion 12 steps (6 s).

=====================  ==================  ==========================================================================
key                    shape (unbatched)   meaning
=====================  ==================  ==========================================================================
agents                 [N, H, 8]           N nearest agents, H history frames (oldest first, last = now);
                                           x, y, cos h, sin h, vx, vy, length, width
agents_valid           [N, H] bool         agent present in that frame
ego_hist               [H, 8]              the ego's own history, same features (last frame is 0, 0, 1, 0, v, 0, ...)
ego_status             [6]                 speed m/s, acceleration m/s² and yaw rate rad/s (both measured over the
                                           last 0.5 s), lateral offset to lane centre
                                           m (left +), heading relative to lane rad, speed limit m/s
map                    [M, P, 4]           M lane centre-line polylines, P points: x, y, cos, sin of lane direction
map_valid              [M, P] bool         point present
agents_future          [N, 12, 5]          (data only) 6 s of ground truth at 0.5 s: x, y, heading, length, width
agents_future_valid    [N, 12] bool        (data only)
ego_future             [6, 3]              (data only) 3 s plan target: x, y, heading
ego_future_valid       [6] bool            (data only) false past the end of the logged episode
critical               [N]                 (data only) criticality in [0, 1] (1 = the agent's future comes closest
                                           to the ego's future; 0 = never within the criticality radius)
meta                   sub-TensorDict      (data only) scenario (int index into SCENARIOS), seed, episode, step,
                                           adversary (agent slot of the adversary, -1 if absent or not in view)
=====================  ==================  ==========================================================================

Any number of leading batch dimensions is allowed; :func:`validate_scene` checks the trailing shapes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict

from focalad_rl.config import InputError
from focalad_rl.constants import POLICY_DT, POLICY_FREQUENCY, SIMULATION_FREQUENCY  # noqa: F401  (the timing)

NUM_AGENTS = 16
HISTORY_FRAMES = 4
AGENT_FEATURES = 8
EGO_STATUS_FEATURES = 6
NUM_LANES = 6
LANE_POINTS = 20
MAP_FEATURES = 4
MOTION_STEPS = 12  # 6 s
PLAN_STEPS = 6  # 3 s
FUTURE_FEATURES = 5

AGENT_FEATURE_NAMES = ("x", "y", "cos_h", "sin_h", "vx", "vy", "length", "width")
EGO_STATUS_NAMES = ("speed", "acceleration", "yaw_rate", "lane_offset", "lane_heading", "speed_limit")

#: The shipped scenarios, in a fixed order: ``meta["scenario"]`` of a stored sample is the index. The scenario
#: registry (envs/registry.py) registers these first, in this order, and checks it; a scenario added there takes
#: the next index. Everything that lists scenarios reads the registry.
SCENARIOS = ("nominal", "cut-in", "sudden-brake", "tailgate", "blind-spot", "merge")
#: the per-episode mixture: nominal, or one of the adversarial scenarios (``focalad/adversarial-v0``)
MIXTURE = "adversarial"


def env_id(scenario: str) -> str:
    """The registered gymnasium id of a scenario type or the mixture, e.g. ``cut-in`` → ``focalad/cut-in-v0``."""
    return f"focalad/{scenario}-v0"


@dataclass(frozen=True)
class Field:
    """One key of the contract: trailing shape and dtype kind ('float' or 'bool')."""

    shape: tuple[int, ...]
    kind: str
    data_only: bool = False


SCENE_FIELDS: dict[str, Field] = {
    "agents": Field((NUM_AGENTS, HISTORY_FRAMES, AGENT_FEATURES), "float"),
    "agents_valid": Field((NUM_AGENTS, HISTORY_FRAMES), "bool"),
    "ego_hist": Field((HISTORY_FRAMES, AGENT_FEATURES), "float"),
    "ego_status": Field((EGO_STATUS_FEATURES,), "float"),
    "map": Field((NUM_LANES, LANE_POINTS, MAP_FEATURES), "float"),
    "map_valid": Field((NUM_LANES, LANE_POINTS), "bool"),
    "agents_future": Field((NUM_AGENTS, MOTION_STEPS, FUTURE_FEATURES), "float", data_only=True),
    "agents_future_valid": Field((NUM_AGENTS, MOTION_STEPS), "bool", data_only=True),
    "ego_future": Field((PLAN_STEPS, 3), "float", data_only=True),
    "ego_future_valid": Field((PLAN_STEPS,), "bool", data_only=True),
    "critical": Field((NUM_AGENTS,), "float", data_only=True),
}
OBSERVATION_KEYS = tuple(k for k, f in SCENE_FIELDS.items() if not f.data_only)
META_KEYS = ("scenario", "seed", "episode", "step", "adversary")


class SceneError(InputError):
    """A scene that breaks the contract; the message names the key and what is wrong."""


def validate_scene(scene: TensorDict, *, require_data: bool = False, where: str = "scene") -> TensorDict:
    """Check ``scene`` against the contract and return it unchanged.

    Args:
        scene: a TensorDict with any leading batch dims.
        require_data: also require the data-only keys (futures, criticality, meta).
        where: a label (file name, env id) put in front of every message.

    Raises:
        SceneError: naming the first missing key, wrong shape or dtype, or non-finite value.
    """
    keys = [k for k, f in SCENE_FIELDS.items() if require_data or not f.data_only]
    for key in keys:
        field = SCENE_FIELDS[key]
        if key not in scene:
            raise SceneError(f"{where}: missing key '{key}' (expected shape [..., {_fmt(field.shape)}])")
        value = scene.get(key)
        if not isinstance(value, torch.Tensor):
            raise SceneError(f"{where}: key '{key}' is {type(value).__name__}, expected a tensor")
        trailing = tuple(value.shape[value.ndim - len(field.shape):]) if value.ndim >= len(field.shape) else ()
        if trailing != field.shape:
            raise SceneError(
                f"{where}: key '{key}' has shape {list(value.shape)}, expected [..., {_fmt(field.shape)}]"
            )
        if field.kind == "bool":
            if value.dtype != torch.bool:
                raise SceneError(f"{where}: key '{key}' has dtype {value.dtype}, expected torch.bool")
        else:
            if not value.is_floating_point():
                raise SceneError(f"{where}: key '{key}' has dtype {value.dtype}, expected a float dtype")
            bad = ~torch.isfinite(value)
            if bad.any():
                first = [int(i) for i in bad.nonzero()[0].tolist()]
                raise SceneError(f"{where}: key '{key}' holds a non-finite value at index {first}")
    if require_data:
        if "meta" not in scene:
            raise SceneError(f"{where}: missing key 'meta' (sub-TensorDict with {', '.join(META_KEYS)})")
        for key in META_KEYS:
            if ("meta", key) not in scene.keys(include_nested=True):
                raise SceneError(f"{where}: missing key 'meta.{key}'")
        critical = scene.get("critical")
        if ((critical < 0) | (critical > 1)).any():
            raise SceneError(f"{where}: key 'critical' must lie in [0, 1], got min {critical.min():.3g} "
                             f"max {critical.max():.3g}")
    return scene


def _fmt(shape: tuple[int, ...]) -> str:
    return ", ".join(str(s) for s in shape)


def world_to_ego(xy: np.ndarray, heading: np.ndarray | float, ego_xy: np.ndarray, ego_heading: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Convert highway-env world positions/headings to the ego frame.

    highway-env: x along the road, y towards the right-hand lanes, heading clockwise-positive as seen on screen
    (it is the angle in a y-down frame). Ego frame: x forward, y left, counter-clockwise angles.

    Args:
        xy: [..., 2] world positions, m.
        heading: [...] world headings, rad.
        ego_xy: [2] ego world position, m.
        ego_heading: ego world heading, rad.

    Returns:
        (xy_ego [..., 2], heading_ego [...]) with heading_ego wrapped to (-pi, pi].
    """
    d = np.asarray(xy, dtype=np.float64) - np.asarray(ego_xy, dtype=np.float64)
    c, s = np.cos(ego_heading), np.sin(ego_heading)
    # rotate into the ego's heading (in the y-down world), then flip y so that left is positive
    forward = c * d[..., 0] + s * d[..., 1]
    right = -s * d[..., 0] + c * d[..., 1]
    out = np.stack([forward, -right], axis=-1)
    rel = -(np.asarray(heading, dtype=np.float64) - ego_heading)
    return out, wrap_angle(rel)


def world_velocity_to_ego(v: np.ndarray, ego_heading: float) -> np.ndarray:
    """Rotate [..., 2] world velocities (m/s) into the ego frame (x forward, y left)."""
    v = np.asarray(v, dtype=np.float64)
    c, s = np.cos(ego_heading), np.sin(ego_heading)
    forward = c * v[..., 0] + s * v[..., 1]
    right = -s * v[..., 0] + c * v[..., 1]
    return np.stack([forward, -right], axis=-1)


def ego_to_world(xy_ego: np.ndarray, ego_xy: np.ndarray, ego_heading: float) -> np.ndarray:
    """Inverse of :func:`world_to_ego` for positions: [..., 2] ego-frame → world, m."""
    p = np.asarray(xy_ego, dtype=np.float64)
    forward, right = p[..., 0], -p[..., 1]
    c, s = np.cos(ego_heading), np.sin(ego_heading)
    x = c * forward - s * right
    y = s * forward + c * right
    return np.stack([x, y], axis=-1) + np.asarray(ego_xy, dtype=np.float64)


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Wrap angles (rad) to (-pi, pi]."""
    a = np.asarray(a, dtype=np.float64)
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


def empty_scene(batch_size: tuple[int, ...] = (), *, with_data: bool = False) -> TensorDict:
    """A scene of zeros with every mask false (nothing observed), for building and tests."""
    out = {}
    for key, field in SCENE_FIELDS.items():
        if field.data_only and not with_data:
            continue
        dtype = torch.bool if field.kind == "bool" else torch.float32
        out[key] = torch.zeros((*batch_size, *field.shape), dtype=dtype)
    td = TensorDict(out, batch_size=batch_size)
    if with_data:
        meta = {k: torch.zeros(tuple(batch_size), dtype=torch.int64) for k in META_KEYS}
        meta["adversary"] -= 1
        td["meta"] = TensorDict(meta, batch_size=batch_size)
    return td


def with_bool_masks(fields: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The env's masks (int8 0/1, a 0/1 ``Box`` because torchrl can't map an nd ``MultiBinary``) as the contract's
    bool masks; other keys unchanged. The one place that converts."""
    return {key: value.bool() if key in SCENE_FIELDS and SCENE_FIELDS[key].kind == "bool" else value
            for key, value in fields.items()}


def scene_from_observation(obs: dict[str, np.ndarray]) -> TensorDict:
    """Turn an env observation (numpy, masks as 0/1 int8) into a contract scene TensorDict."""
    out = {}
    for key in OBSERVATION_KEYS:
        if key not in obs:
            raise SceneError(f"observation: missing key '{key}'")
        value = torch.as_tensor(np.asarray(obs[key]))
        out[key] = value if SCENE_FIELDS[key].kind == "bool" else value.float()
    out = with_bool_masks(out)
    batch = tuple(out["agents"].shape[:-3])
    return TensorDict(out, batch_size=batch)
