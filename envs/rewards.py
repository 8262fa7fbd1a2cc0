"""Collision-penalised rewards, each term reported in ``info["rewards"]``.

Defaults (``envs/config.py`` RewardParams) and why: the per-step reward is **non-negative while driving well**
(progress = forward speed / reward_speed clipped to [0, 1], plus a small lane-centre term), and a collision or
leaving the road **ends the episode** with a one-off penalty. highway-env's documentation and CaRL both argue
for this shape: with negative per-step rewards an agent learns to end episodes early (crash on purpose), while
non-negative progress plus termination makes every collision cost all the reward it would still have earned.
Time-to-collision and jerk penalties are available but off by default, so the default objective stays
"make progress, do not crash".
"""

from __future__ import annotations

import numpy as np

TTC_CAP = 100.0  # s: "no conflict"


def time_to_collision(ego, vehicles) -> float:
    """Smallest time (s) until the ego's front meets a vehicle ahead in its lane at current speeds."""
    best = TTC_CAP
    lane = ego.lane
    s_ego, _ = lane.local_coordinates(ego.position)
    for other in vehicles:
        if other is ego:
            continue
        s, r = lane.local_coordinates(other.position)
        if s <= s_ego or abs(r) > (lane.width_at(s) + other.WIDTH) / 2:
            continue
        closing = ego.speed - float(np.dot(other.velocity, ego.direction))
        gap = s - s_ego - (ego.LENGTH + other.LENGTH) / 2
        if closing > 1e-6:
            best = min(best, max(gap, 0.0) / closing)
    return best


def reward_terms(env, weights: dict, jerk: float) -> dict[str, float]:
    """Unweighted terms in [0, 1] (penalties as positive magnitudes) for the current state."""
    ego = env.vehicle
    forward_speed = ego.speed * np.cos(ego.heading - ego.lane.heading_at(ego.lane.local_coordinates(
        ego.position)[0]))
    _, lateral = ego.lane.local_coordinates(ego.position)
    terms = {
        "progress": float(np.clip(forward_speed / weights["reward_speed"], 0.0, 1.0)),
        "lane_centre": float(1.0 - min(abs(lateral) / (ego.lane.width_at(0) / 2), 1.0)),
        "collision": float(ego.crashed),
        "offroad": float(not ego.on_road),
        "ttc": 0.0,
        "jerk": float(min(abs(jerk) / weights["jerk_scale"], 1.0)),
    }
    if weights["ttc"] > 0:  # only paid for when used: it walks every vehicle
        ttc = time_to_collision(ego, env.road.vehicles)
        terms["ttc"] = float(max(0.0, 1.0 - ttc / weights["ttc_threshold"]))
    return terms


def total_reward(terms: dict[str, float], weights: dict) -> float:
    """Weighted sum: progress and lane-centre positive, collision/offroad/ttc/jerk subtracted."""
    reward = weights["progress"] * terms["progress"] + weights["lane_centre"] * terms["lane_centre"]
    if terms["collision"] or terms["offroad"]:
        reward = 0.0  # no progress credit for the crashing step
    reward -= weights["collision"] * terms["collision"] + weights["offroad"] * terms["offroad"]
    reward -= weights["ttc"] * terms["ttc"] + weights["jerk"] * terms["jerk"]
    return float(reward)
