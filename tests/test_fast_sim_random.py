"""Randomised differential test of the fast layer: random scenes with the edge cases the fast paths special-case
(signed zeros, exactly centred and straight vehicles, rotated/sine/circular lanes, float32 speeds and headings,
obstacles, connected-lane neighbour search), stepped with stock highway-env and with ``enable_fast_simulation``;
every vehicle's state must match bit for bit after each of 30 substeps."""

import copy
import warnings

import numpy as np
import pytest
from highway_env.road.lane import CircularLane, SineLane, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import Obstacle

from focalad_rl.envs.fast import enable_fast_simulation


def network(kind):
    net = RoadNetwork()
    if kind == "axis":
        for i in range(4): net.add_lane("a", "b", StraightLane([0, 4*i], [3000, 4*i]))
    elif kind == "rotated":
        for i in range(3): net.add_lane("a", "b", StraightLane([0, 4*i], [3000, 4*i + 300]))
    elif kind == "mixed":
        for i in range(2): net.add_lane("a", "b", StraightLane([0, 4*i], [200, 4*i]))
        for i in range(2): net.add_lane("b", "c", StraightLane([200, 4*i], [3000, 4*i]))
        net.add_lane("b", "c", SineLane([200, 8], [3000, 8], 2.0, np.pi/100, 0.0))
        net.add_lane("x", "y", CircularLane([100, 60], 40, 0, np.pi))
    return net

def state(road):
    out = []
    for v in road.vehicles:
        a = v.action
        out.append((v.position.tobytes(), repr(v.heading), type(v.heading).__name__, repr(v.speed), type(v.speed).__name__,
                    v.crashed, v.lane_index, getattr(v, "target_lane_index", None), repr(getattr(v, "timer", None)),
                    tuple((k, repr(a[k]), type(a[k]).__name__) for k in sorted(a)), repr(getattr(v, "impact", None))))
    return out

def scene(rng, kind):
    net = network(kind)
    road = Road(net, np_random=np.random.default_rng(0), record_history=False,
                neighbour_vehicles_connected_lanes=bool(rng.random() < 0.3))
    lanes = net.lanes_list()
    n = int(rng.integers(2, 20))
    for _ in range(n):
        lane = lanes[int(rng.integers(len(lanes)))]
        s = float(rng.uniform(0, min(lane.length, 400)))
        centred = rng.random() < 0.5
        r = 0.0 if centred else float(rng.normal(0, 1.0))
        pos = lane.position(s, r)
        heading = lane.heading_at(s) if centred else lane.heading_at(s) + float(rng.normal(0, 0.05))
        speed = float(rng.choice([0.0, -0.0, 1e-3, 25.0, float(rng.uniform(-5, 40))]))
        cls = IDMVehicle if rng.random() < 0.85 else (ControlledVehicle if rng.random() < 0.5 else Vehicle)
        v = cls(road, pos, heading, speed)
        if isinstance(v, IDMVehicle):
            if rng.random() < 0.7: v.randomize_behavior()
            v.target_speed = float(rng.choice([speed, 20.0, 30.0, 0.0]))
            if rng.random() < 0.1: v.target_speed = int(v.target_speed)
        if isinstance(v, ControlledVehicle) and not isinstance(v, IDMVehicle):
            v.target_speed = 20.0
        if rng.random() < 0.05: v.speed = np.float32(v.speed)
        if rng.random() < 0.05: v.heading = np.float32(v.heading)
        road.vehicles.append(v)
    if rng.random() < 0.3:
        road.objects.append(Obstacle(road, lanes[0].position(float(rng.uniform(0, 300)), 0.0)))
    return road


@pytest.mark.parametrize("seed", [0, 1])
def test_fast_layer_matches_stock_on_random_scenes(seed):
    warnings.filterwarnings("ignore")
    rng = np.random.default_rng(seed)
    for trial in range(30):
        kind = ["axis", "rotated", "mixed"][trial % 3]
        stock = scene(rng, kind)
        fast = copy.deepcopy(stock)
        enable_fast_simulation(fast)
        for step in range(30):
            with np.errstate(all="ignore"):
                stock.act()
                stock.step(0.1)
                fast.act()
                fast.step(0.1)
            assert state(stock) == state(fast), f"{kind} scene {trial} diverged at substep {step}"
