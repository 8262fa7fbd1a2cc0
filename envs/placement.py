"""What scenario setups share: where the ego starts and how they pick lanes.

Placement is computed so that the situation a scenario's parameters describe holds at the *first decision*
(after the warm-up): e.g. a blocking car is ``block_distance`` ahead at t = 0, a merging car reaches ``time_gap``
ahead of the ego at ``merge_time``. A setup only calls the env it is given (its config, ego and ``add_scripted``).
"""

from __future__ import annotations

EGO_START_X = 200.0  # m from the road's start, so the window behind the ego is on the road


def random_lane(env, rng) -> int:
    """Any main lane, uniformly."""
    return int(rng.integers(env.config["lanes_count"]))


def edge_lane(env, rng) -> int:
    """The leftmost or the rightmost lane, with equal odds (one neighbour only)."""
    return 0 if rng.random() < 0.5 else env.config["lanes_count"] - 1


def rightmost_lane(env, rng) -> int:
    """The rightmost lane (beside the on-ramp)."""
    return env.config["lanes_count"] - 1


def adjacent_lane(env, lane: int, rng) -> int:
    """A lane next to ``lane``, uniformly among those that exist."""
    options = [n for n in (lane - 1, lane + 1) if 0 <= n < env.config["lanes_count"]]
    return options[int(rng.integers(len(options)))]
