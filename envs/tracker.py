"""Low-level trajectory tracking: turns a planned trajectory into steering and acceleration every sim step.

The plan is 6 waypoints 0.5 s apart (3 s) fixed in the world at the decision time. Between waypoints the
reference is a cubic Hermite curve in time whose node velocities come from central differences (and, at the
start, the ego's own velocity), so the reference position, velocity and acceleration are smooth. Longitudinal
control is feedforward acceleration plus P terms on speed and along-track position error; lateral control is
feedforward curvature plus a heading loop that also corrects the cross-track error (Stanley-like), converted to
the front-wheel angle of highway-env's kinematic bicycle (rear and front axles at LENGTH/2 from the centre).

All quantities are in highway-env's world frame (x along the road, y towards the right-hand lanes, heading from x
towards y): the geometry is that of an ordinary right-handed plane, only drawn y-down.
"""

from __future__ import annotations

import math

import numpy as np

from focalad_rl.constants import MAX_BRAKING
from focalad_rl.scene import POLICY_DT

KP_SPEED = 2.0  # 1/s: speed error → acceleration
KP_POSITION = 1.0  # 1/s²: along-track position error → acceleration
KP_HEADING = 5.0  # 1/s: heading error → yaw rate (highway-env's controllers use the same 0.2 s time constant)
KP_LATERAL = 1.2  # 1/s: cross-track error → lateral speed command
MAX_STEERING = math.pi / 3  # rad, as highway-env's ControlledVehicle
MAX_ACCELERATION = 6.0  # m/s²
STAND_DISPLACEMENT = 0.5  # m: a plan whose end lies less than this far ahead means "stop here"


class PlanReference:
    """A time-parametrised reference built from a decision-time plan.

    Args:
        waypoints: [K, 2] world positions at t = 0.5, 1.0, ... s after the decision, m.
        origin: [2] ego position at the decision time, m.
        velocity: [2] ego velocity at the decision time, m/s.
    """

    def __init__(self, waypoints: np.ndarray, origin: np.ndarray, velocity: np.ndarray):
        points = np.vstack([np.asarray(origin, dtype=np.float64), np.asarray(waypoints, dtype=np.float64)])
        self.points = points  # [K+1, 2], node k at time k * POLICY_DT
        diffs = np.diff(points, axis=0) / POLICY_DT
        node_velocity = np.empty_like(points)
        node_velocity[0] = velocity
        node_velocity[1:-1] = 0.5 * (diffs[:-1] + diffs[1:])
        node_velocity[-1] = diffs[-1]
        self.node_velocity = node_velocity
        self.horizon = POLICY_DT * (len(points) - 1)

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference (position [2], velocity [2], acceleration [2]) at ``t`` seconds after the decision.

        Past the horizon the last segment's velocity is held (constant-velocity extrapolation).
        """
        if t >= self.horizon:
            v = self.node_velocity[-1]
            return self.points[-1] + v * (t - self.horizon), v, np.zeros(2)
        k = min(int(t / POLICY_DT), len(self.points) - 2)
        h = POLICY_DT
        u = (t - k * h) / h
        p0, p1 = self.points[k], self.points[k + 1]
        m0, m1 = self.node_velocity[k] * h, self.node_velocity[k + 1] * h
        # cubic Hermite basis and its derivatives in u
        h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
        d00, d10, d01, d11 = 6 * u**2 - 6 * u, 3 * u**2 - 4 * u + 1, -6 * u**2 + 6 * u, 3 * u**2 - 2 * u
        s00, s10, s01, s11 = 12 * u - 6, 6 * u - 4, -12 * u + 6, 6 * u - 2
        position = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
        velocity = (d00 * p0 + d10 * m0 + d01 * p1 + d11 * m1) / h
        acceleration = (s00 * p0 + s10 * m0 + s01 * p1 + s11 * m1) / (h * h)
        return position, velocity, acceleration


def track(reference: PlanReference, t: float, position: np.ndarray, heading: float, speed: float,
          length: float, dt: float) -> tuple[float, float]:
    """Steering (rad) and acceleration (m/s²) that follow ``reference`` from the current state.

    Args:
        reference: the plan being followed.
        t: seconds since the decision.
        position: [2] world position, m. heading: rad. speed: m/s. length: vehicle length, m.
        dt: simulation step, s. The feedforward velocity and acceleration are read half a step ahead (the
            command holds over the whole step), but the position error compares the reference *now* with the
            position *now*: reading it half a step ahead too is a constant lead of v·dt/2 (1.25 m at 25 m/s) that
            the position loop turned into ≈ +1.25 m/s² after every replan.
    """
    forward = np.array([math.cos(heading), math.sin(heading)])
    if float((reference.points[-1] - reference.points[0]) @ forward) < STAND_DISPLACEMENT:
        # a plan that stands or points backwards (the car never reverses): stop, holding the heading
        return 0.0, -min(MAX_BRAKING, max(speed, 0.0) / dt)
    ref_p, ref_v_now, _ = reference.state(t)
    _, ref_v, ref_a = reference.state(t + 0.5 * dt)
    ref_speed = float(np.hypot(ref_v[0], ref_v[1]))
    ref_speed_now = float(np.hypot(ref_v_now[0], ref_v_now[1]))
    if ref_speed > 0.1:
        tangent = ref_v / ref_speed
    else:
        tangent = forward
    normal = np.array([-tangent[1], tangent[0]])
    error = ref_p - position
    along, cross = float(error @ tangent), float(error @ normal)

    acceleration = float(ref_a @ tangent) + KP_SPEED * (ref_speed_now - speed) + KP_POSITION * along
    acceleration = min(max(acceleration, -MAX_BRAKING), MAX_ACCELERATION)
    acceleration = max(acceleration, -max(speed, 0.0) / dt)  # come to rest within the step, never reverse

    # feedforward curvature of the reference, then a heading loop that also pulls in the cross-track error
    curvature = float(ref_v[0] * ref_a[1] - ref_v[1] * ref_a[0]) / max(ref_speed, 0.5) ** 3
    path_heading = math.atan2(tangent[1], tangent[0])
    moving = max(speed, 1.0)
    correction = math.asin(min(max(KP_LATERAL * cross / moving, -1.0), 1.0))
    heading_error = _wrap(path_heading + min(max(correction, -math.pi / 4), math.pi / 4) - heading)
    yaw_rate = curvature * speed + KP_HEADING * heading_error
    slip = math.asin(min(max(length / 2 / moving * yaw_rate, -1.0), 1.0))
    steering = math.atan(2 * math.tan(slip))
    steering = min(max(steering, -MAX_STEERING), MAX_STEERING)
    return steering, acceleration


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi
