"""Fixed input scales: raw contract features (metres, m/s, radians) → O(1) network inputs.

Dividing by a typical magnitude keeps every first layer in the range its default initialisation expects; the
scales are constants (not learned, not fitted to data) so a checkpoint means the same thing on any data set.
"""

from __future__ import annotations

from focalad_rl.scene import AGENT_FEATURE_NAMES, EGO_STATUS_NAMES, POLICY_DT

POSITION_SCALE = 50.0  # m, about the half-width of the observed window
SPEED_SCALE = 20.0  # m/s, a typical highway speed
SIZE_SCALE = 5.0  # m, a car length

_AGENT = {"x": POSITION_SCALE, "y": POSITION_SCALE, "cos_h": 1.0, "sin_h": 1.0, "vx": SPEED_SCALE,
          "vy": SPEED_SCALE, "length": SIZE_SCALE, "width": SIZE_SCALE}
_EGO_STATUS = {"speed": SPEED_SCALE, "acceleration": 5.0, "yaw_rate": 0.5, "lane_offset": 2.0,
               "lane_heading": 0.5, "speed_limit": SPEED_SCALE}

#: per-feature divisor for ``agents`` / ``ego_hist`` (order of AGENT_FEATURE_NAMES)
AGENT_FEATURE_SCALE = tuple(_AGENT[name] for name in AGENT_FEATURE_NAMES)
#: per-feature divisor for ``ego_status`` (order of EGO_STATUS_NAMES)
EGO_STATUS_SCALE = tuple(_EGO_STATUS[name] for name in EGO_STATUS_NAMES)
#: per-feature divisor for ``map`` points: x, y, cos, sin
MAP_FEATURE_SCALE = (POSITION_SCALE, POSITION_SCALE, 1.0, 1.0)
#: metres per unit of a predicted per-step residual displacement (one POLICY_DT step)
STEP_RESIDUAL_SCALE = SPEED_SCALE * POLICY_DT * 0.25
