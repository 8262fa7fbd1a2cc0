"""The scene observation: the contract of ``focalad_rl/scene.py`` computed from the ground-truth log.

The N nearest vehicles by centre distance (behind the ego included, unlike highway-env's Kinematics default),
H = 4 frames at 0.5 s, all in the ego frame of the current decision, plus the ego's history and status and the
lane centre lines around it. Masks are ``int8`` 0/1 (a 0/1 ``Box``); ``scene_from_observation``
turns an observation into the bool TensorDict of the contract.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.observation import ObservationType
from highway_env.road.lane import StraightLane

from focalad_rl import scene as S
from focalad_rl.constants import SPEED_LIMIT
from focalad_rl.episode_log import HEADING, LENGTH, SPEED, VX, VY, WIDTH, Snapshot, X, Y

MAP_BEHIND = 30.0  # m of lane centre line sampled behind the ego
MAP_AHEAD = 90.0  # m ahead
POSITION_BOUND = 1000.0  # m: observation box bounds (generous; the values are ego-relative)


def observation_space() -> spaces.Dict:
    """The gymnasium Dict space of a scene observation."""
    out = {}
    for key in S.OBSERVATION_KEYS:
        field = S.SCENE_FIELDS[key]
        if field.kind == "bool":
            out[key] = spaces.Box(0, 1, shape=field.shape, dtype=np.int8)  # torchrl can't map nd MultiBinary
        else:
            out[key] = spaces.Box(-POSITION_BOUND, POSITION_BOUND, shape=field.shape, dtype=np.float32)
    return spaces.Dict(out)


def agent_features(states: np.ndarray, ego_xy: np.ndarray, ego_heading: float) -> np.ndarray:
    """[..., 8] contract features (x, y, cos h, sin h, vx, vy, length, width) in the ego frame."""
    xy, heading = S.world_to_ego(states[..., [X, Y]], states[..., HEADING], ego_xy, ego_heading)
    v = S.world_velocity_to_ego(states[..., [VX, VY]], ego_heading)
    return np.concatenate([xy, np.cos(heading)[..., None], np.sin(heading)[..., None], v,
                           states[..., [LENGTH]], states[..., [WIDTH]]], axis=-1)


def build_scene(history: list[Snapshot], road, ego, noise: dict | None = None,
                rng: np.random.Generator | None = None) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The observation dict at the latest snapshot of ``history`` (oldest first; the ego is row 0), and the
    [N] int64 stable ids of the vehicles in each agent slot (-1 for an empty slot)."""
    n, h = S.NUM_AGENTS, S.HISTORY_FRAMES
    frames = history[-h:]
    current = frames[-1]
    ego_state = current.states[0]
    ego_xy, ego_heading = ego_state[[X, Y]], float(ego_state[HEADING])

    # nearest agents at the current frame; ties broken by id so the order is deterministic
    others = current.states[1:]
    dist = np.hypot(others[:, X] - ego_xy[0], others[:, Y] - ego_xy[1])
    order = np.lexsort((current.ids[1:], dist))[:n]
    selected = current.ids[1:][order]

    agents = np.zeros((n, h, S.AGENT_FEATURES), dtype=np.float64)
    valid = np.zeros((n, h), dtype=bool)
    ego_hist = np.zeros((h, S.AGENT_FEATURES), dtype=np.float64)
    offset = h - len(frames)  # missing early frames stay invalid
    slot_of = {i: slot for slot, i in enumerate(selected.tolist())}
    blocks, slots, cols = [], [], []  # every (slot, frame) present, frame by frame, rows in log order
    for f, snap in enumerate(frames):
        rows = []
        for row, vid in enumerate(snap.ids.tolist()):
            slot = slot_of.get(vid)
            if slot is not None:
                rows.append(row)
                slots.append(slot)
        if rows:
            blocks.append(snap.states[rows])
            cols += [offset + f] * len(rows)
    if blocks:  # one vectorised frame change for all of them
        gathered = blocks[0] if len(blocks) == 1 else np.concatenate(blocks)
        agents[slots, cols] = agent_features(gathered, ego_xy, ego_heading)
        valid[slots, cols] = True
    ego_rows = np.array([snap.states[0] for snap in frames])
    ego_hist[offset:] = agent_features(ego_rows, ego_xy, ego_heading)

    if noise is not None and noise.get("enabled") and rng is not None:
        _add_detection_noise(agents, valid, noise, rng)

    lane_map, lane_valid = _lane_map(road, ego_xy, ego_heading)
    slot_ids = np.full(n, -1, dtype=np.int64)
    slot_ids[: len(selected)] = selected
    return {
        "agents": agents.astype(np.float32),
        "agents_valid": valid.astype(np.int8),
        "ego_hist": ego_hist.astype(np.float32),
        "ego_status": _ego_status(frames, road, ego).astype(np.float32),
        "map": lane_map.astype(np.float32),
        "map_valid": lane_valid.astype(np.int8),
    }, slot_ids


def _ego_status(frames: list[Snapshot], road, ego) -> np.ndarray:
    state = frames[-1].states[0]
    yaw_rate = 0.0
    if len(frames) > 1:
        change = S.wrap_angle(state[HEADING] - frames[-2].states[0][HEADING])
        yaw_rate = -float(change) / S.POLICY_DT  # ego frame turns counter-clockwise
    lane = road.network.get_lane(ego.lane_index)
    s, r = lane.local_coordinates(ego.position)
    lane_heading = -float(S.wrap_angle(ego.heading - lane.heading_at(s)))
    limit = lane.speed_limit if lane.speed_limit is not None else SPEED_LIMIT
    # measured over the last decision, never the controller's current command: feeding the command lets an
    # imitation policy copy the expert's braking instead of learning when to brake (causal confusion)
    acceleration = 0.0
    if len(frames) > 1:
        acceleration = float(state[SPEED] - frames[-2].states[0][SPEED]) / S.POLICY_DT
    return np.array([state[SPEED], acceleration, yaw_rate, -r, lane_heading, limit], dtype=np.float64)


def road_lanes(road) -> list:
    """The road's lanes in network order (at most NUM_LANES), cached on the road: the network never changes."""
    lanes = getattr(road, "_focalad_lanes", None)
    if lanes is None:
        lanes = [lane for _, to_dict in road.network.graph.items() for _, lane_list in to_dict.items()
                 for lane in lane_list][: S.NUM_LANES]
        road._focalad_lanes = lanes
    return lanes


_MAP_OFFSETS = np.linspace(-MAP_BEHIND, MAP_AHEAD, S.LANE_POINTS)  # m along each lane around the ego; read only


def _lane_map(road, ego_xy: np.ndarray, ego_heading: float) -> tuple[np.ndarray, np.ndarray]:
    lanes = road_lanes(road)
    lane_map = np.zeros((S.NUM_LANES, S.LANE_POINTS, S.MAP_FEATURES), dtype=np.float64)
    lane_valid = np.zeros((S.NUM_LANES, S.LANE_POINTS), dtype=bool)
    offsets = _MAP_OFFSETS
    count = len(lanes)
    if count and all(isinstance(lane, StraightLane) for lane in lanes):
        # exact closed form for all lanes at once: the same element-wise operations as lane by lane
        s = np.array([lane.local_coordinates(ego_xy)[0] for lane in lanes])[:, None] + offsets
        lane_valid[:count] = (s >= 0.0) & (s <= np.array([lane.length for lane in lanes])[:, None])
        starts = np.array([lane.start for lane in lanes], dtype=np.float64)
        directions = np.array([lane.direction for lane in lanes], dtype=np.float64)
        points = starts[:, None, :] + s[:, :, None] * directions[:, None, :]
        headings = np.repeat(np.array([lane.heading for lane in lanes], dtype=np.float64)[:, None],
                             S.LANE_POINTS, axis=1)
    else:
        points = np.zeros((count, S.LANE_POINTS, 2))
        headings = np.zeros((count, S.LANE_POINTS))
        for m, lane in enumerate(lanes):
            s0, _ = lane.local_coordinates(ego_xy)
            s = s0 + offsets
            lane_valid[m] = (s >= 0.0) & (s <= lane.length)
            if isinstance(lane, StraightLane):  # exact closed form, no per-point Python calls
                points[m] = lane.start[None, :] + s[:, None] * lane.direction[None, :]
                headings[m] = lane.heading
            else:
                points[m] = [lane.position(si, 0.0) for si in s]
                headings[m] = [lane.heading_at(si) for si in s]
    xy, heading = S.world_to_ego(points, headings, ego_xy, ego_heading)  # all lanes in one transform
    lane_map[:count, :, 0:2] = xy
    lane_map[:count, :, 2] = np.cos(heading)
    lane_map[:count, :, 3] = np.sin(heading)
    lane_map[~lane_valid] = 0.0
    return lane_map, lane_valid


def _add_detection_noise(agents: np.ndarray, valid: np.ndarray, noise: dict, rng: np.random.Generator) -> None:
    """Perception-like corruption, in place: jitter, missed detections and ghost agents."""
    n, h, _ = agents.shape
    agents[..., 0:2] += rng.normal(0.0, noise["position_std"], size=(n, h, 2))
    dh = rng.normal(0.0, noise["heading_std"], size=(n, h))
    c, s = agents[..., 2].copy(), agents[..., 3].copy()
    agents[..., 2], agents[..., 3] = c * np.cos(dh) - s * np.sin(dh), s * np.cos(dh) + c * np.sin(dh)
    agents[..., 4:6] += rng.normal(0.0, noise["velocity_std"], size=(n, h, 2))
    valid &= rng.random((n, h)) >= noise["miss_probability"]
    ghosts = rng.poisson(noise["false_positives"])
    free = np.flatnonzero(~valid.any(axis=1))[:ghosts]
    for slot in free:
        x, y = rng.uniform(-30, 60), rng.uniform(-8, 8)
        agents[slot] = 0.0
        agents[slot, :, 0:2] = (x, y)
        agents[slot, :, 2] = 1.0
        agents[slot, :, 6:8] = (5.0, 2.0)
        valid[slot] = True
    agents[~valid] = 0.0


class SceneObservation(ObservationType):
    """highway-env ObservationType wrapper around :func:`build_scene`."""

    def __init__(self, env, **kwargs) -> None:
        super().__init__(env)

    def space(self) -> spaces.Space:
        return observation_space()

    def observe(self) -> dict[str, np.ndarray]:
        env = self.env
        obs, self.agent_ids = build_scene(env.ground_truth.snapshots, env.road, env.vehicle,
                                          env.config["detection_noise"], env.noise_rng)
        return obs
