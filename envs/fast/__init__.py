"""Exact fast simulation for highway-env: same seeds and actions, bit-identical episodes, several times faster.

This subpackage is the fast layer; the env switches it on with ``fast_simulation`` (default true) and nothing
outside imports its modules, only the names below: the env (``envs/base_env.py``, which holds the switch) and,
for highway-env's own envs played as they ship, :class:`FastSimulation` (an env wrapper).

Opt in on an already-built road (e.g. right after an env's ``_create_vehicles``)::

    from focalad_rl.envs.fast import enable_fast_simulation, fast_vehicle
    enable_fast_simulation(env.unwrapped.road)      # after every reset: reset() builds a new road
    road.vehicles.append(fast_vehicle(spawned))      # vehicles added later (optional: unconverted ones work)

or build roads directly with :class:`FastRoad` / :class:`FastRoadNetwork`. What is accelerated:

* ``FastRoad.neighbour_vehicles``: per-substep, per-lane cached coordinates instead of N local_coordinates calls;
* ``FastRoad.step``: conservative prefilter (sweep along x, bounding circles, separating axes); stock
  ``handle_collisions`` for the pairs it keeps, in the stock order;
* ``FastRoadNetwork.get_closest_lane_index`` and axis-aligned lanes' ``local_coordinates``: float arithmetic;
* ``fast_class``: steering, IDM and kinematics in Python floats (NumPy only for transcendentals and ``np.dot``,
  on the same values; exact zeros, which straight driving produces, short-cut after a check of the build), and
  a fused ``IDMVehicle.act`` that computes each lane coordinate once.
"""

from __future__ import annotations

import gymnasium as gym
from highway_env.road.road import Road

from focalad_rl.envs.fast.network import (
    AxisAlignedSineLane,
    AxisAlignedStraightLane,
    FastRoadNetwork,
    accelerate_lane,
    accelerate_network,
)
from focalad_rl.envs.fast.road import FastRoad, fast_road_class
from focalad_rl.envs.fast.vehicles import clip_scalar, fast_class, fast_vehicle, velocity_xy

__all__ = [
    "AxisAlignedSineLane",
    "AxisAlignedStraightLane",
    "FastRoad",
    "FastRoadNetwork",
    "FastSimulation",
    "accelerate_lane",
    "accelerate_network",
    "clip_scalar",
    "enable_fast_simulation",
    "fast_class",
    "fast_road_class",
    "fast_vehicle",
    "velocity_xy",
]


def enable_fast_simulation(road: Road) -> Road:
    """Convert a stock road, its network and its vehicles to the fast, bit-identical classes, in place.

    Idempotent. Objects (obstacles, landmarks) keep their class: they have no hot methods.
    """
    road.__class__ = fast_road_class(type(road))
    if road.network is not None:
        accelerate_network(road.network)
    for vehicle in road.vehicles:
        fast_vehicle(vehicle)
    road.invalidate_scene_cache()
    return road


class FastSimulation(gym.Wrapper):
    """A stock highway-env env with the fast layer: its road is converted after every ``reset`` (which builds a
    new one). The stock ids spawn no vehicle during an episode, so one conversion per episode covers it; the
    whole-episode identity with stock code holds for ``highway-v0``, ``highway-fast-v0`` and ``merge-v0``
    (tests/test_fast_sim.py)."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        enable_fast_simulation(self.env.unwrapped.road)
        return obs, info
