"""Physical and interface constants that more than one layer uses: the one place each is defined.

Units: m, s, m/s, m/s². The scene contract (``focalad_rl/scene.py``) re-exports the timing; everything else
imports from here. A quantity only one module uses stays in that module.
"""

from __future__ import annotations

# --- timing (the nuScenes/SparseDrive cadence) -----------------------------------------------------------------
POLICY_DT = 0.5  # s between ego decisions (2 Hz); also the spacing of plan and motion steps
SIMULATION_FREQUENCY = 10  # Hz
POLICY_FREQUENCY = 2  # Hz

# --- road ------------------------------------------------------------------------------------------------------
LANE_WIDTH = 4.0  # m: every lane of the suite (straight lanes; highway-env's default width)
SPEED_LIMIT = 30.0  # m/s: the road's default limit (env key speed_limit), and what a lane without one reads
TRAFFIC_WINDOW = 60.0  # m: vehicles within this |dx| of the ego make the traffic speed of infos and records

# --- ego dynamics and the rule-based drivers -------------------------------------------------------------------
MAX_BRAKING = 9.0  # m/s²: the hardest the ego brakes (tracker, expert, IDM planner; a hard but physical stop)
STOP_MARGIN = 4.0  # m the rule-based drivers keep to the leader's stopping point
CORRIDOR_MARGIN = 0.2  # m added to the ego's half lane when testing whether another car overlaps its corridor
