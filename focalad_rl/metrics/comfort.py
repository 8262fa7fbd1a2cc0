"""Comfort of an ego trajectory: the share of time steps inside Bench2Drive's comfort thresholds.

Bench2Drive's "Comfortness" adopts nuPlan's ``ego_is_comfortable`` thresholds. The values below are written from
memory of nuPlan's comfort metric as used by Bench2Drive (no network lookup was possible when this was written);
check them against nuPlan's ``ego_is_comfortable`` / Bench2Drive's comfort tooling before publishing numbers.

Derivatives are finite differences (``np.gradient``: central inside, one-sided at the ends) of the sampled
trajectory, without nuPlan's Savitzky-Golay smoothing, so noisy trajectories score less comfortable than there.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from focalad_rl.metrics.arrays import as_float_array

# nuPlan ego_is_comfortable thresholds, as adopted by Bench2Drive (from memory, see module docstring)
MIN_LONGITUDINAL_ACCELERATION = -4.05  # m/s²
MAX_LONGITUDINAL_ACCELERATION = 2.40  # m/s²
MAX_ABS_LATERAL_ACCELERATION = 4.89  # m/s²
MAX_ABS_YAW_RATE = 0.95  # rad/s
MAX_ABS_YAW_ACCELERATION = 1.93  # rad/s²
MAX_ABS_LONGITUDINAL_JERK = 4.13  # m/s³
MAX_ABS_JERK_MAGNITUDE = 8.37  # m/s³


def trajectory_kinematics(trajectory: Any, dt: float) -> dict[str, np.ndarray]:
    """Accelerations, jerks and yaw derivatives along a sampled trajectory.

    Args:
        trajectory: [..., T, 3] x, y (m), heading (rad) in any inertial frame, or [..., T, 2] positions (heading
            then taken from the velocity direction). T >= 2; T >= 4 for meaningful jerks.
        dt: seconds between samples.

    Returns:
        dict of [..., T] arrays: ``longitudinal_acceleration``, ``lateral_acceleration`` (m/s², along / left of
        the heading), ``yaw_rate`` (rad/s), ``yaw_acceleration`` (rad/s²), ``longitudinal_jerk``,
        ``jerk_magnitude`` (m/s³).
    """
    traj = as_float_array(trajectory)
    if traj.shape[-2] < 2:
        raise ValueError(f"need at least 2 time steps, got trajectory shape {list(traj.shape)}")
    axis = traj.ndim - 2
    xy = traj[..., :2]
    velocity = np.gradient(xy, dt, axis=axis)
    if traj.shape[-1] >= 3:
        heading = np.unwrap(traj[..., 2], axis=-1)
    else:
        heading = np.unwrap(np.arctan2(velocity[..., 1], velocity[..., 0]), axis=-1)
    acceleration = np.gradient(velocity, dt, axis=axis)
    jerk = np.gradient(acceleration, dt, axis=axis)
    forward = np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    left = np.stack([-np.sin(heading), np.cos(heading)], axis=-1)
    longitudinal = np.sum(acceleration * forward, axis=-1)
    yaw_rate = np.gradient(heading, dt, axis=-1)
    return {"longitudinal_acceleration": longitudinal,
            "lateral_acceleration": np.sum(acceleration * left, axis=-1),
            "yaw_rate": yaw_rate,
            "yaw_acceleration": np.gradient(yaw_rate, dt, axis=-1),
            "longitudinal_jerk": np.gradient(longitudinal, dt, axis=-1),
            "jerk_magnitude": np.linalg.norm(jerk, axis=-1)}


def comfortable_steps(trajectory: Any, dt: float) -> np.ndarray:
    """[..., T] bool: every comfort quantity of :func:`trajectory_kinematics` is inside its threshold."""
    k = trajectory_kinematics(trajectory, dt)
    lon = k["longitudinal_acceleration"]
    return ((lon >= MIN_LONGITUDINAL_ACCELERATION) & (lon <= MAX_LONGITUDINAL_ACCELERATION)
            & (np.abs(k["lateral_acceleration"]) <= MAX_ABS_LATERAL_ACCELERATION)
            & (np.abs(k["yaw_rate"]) <= MAX_ABS_YAW_RATE)
            & (np.abs(k["yaw_acceleration"]) <= MAX_ABS_YAW_ACCELERATION)
            & (np.abs(k["longitudinal_jerk"]) <= MAX_ABS_LONGITUDINAL_JERK)
            & (k["jerk_magnitude"] <= MAX_ABS_JERK_MAGNITUDE))


def comfort_fraction(trajectory: Any, dt: float) -> np.ndarray | float:
    """Share of time steps inside the comfort thresholds, in [0, 1]: [..., T, 2 or 3] → [...] (float if 1-D)."""
    share = comfortable_steps(trajectory, dt).mean(axis=-1)
    return float(share) if np.ndim(share) == 0 else share
