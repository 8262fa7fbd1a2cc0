"""The fast simulation layer must reproduce stock highway-env bit for bit (np.array_equal, not allclose)."""

from __future__ import annotations

import copy

import gymnasium as gym
import highway_env  # noqa: F401  (registers the stock env ids)
import numpy as np
import pytest
from highway_env.road.lane import CircularLane, SineLane, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle, LinearVehicle
from highway_env.vehicle.controller import ControlledVehicle, MDPVehicle
from highway_env.vehicle.objects import Landmark, Obstacle

from focalad_rl.envs.fast import (
    AxisAlignedStraightLane,
    FastRoad,
    FastRoadNetwork,
    clip_scalar,
    enable_fast_simulation,
    fast_class,
    fast_vehicle,
)

# Small but dense scenes: lane changes and crashes still happen within a few seconds.
SCENARIOS = {
    "highway-v0": {"vehicles_count": 20, "duration": 8},
    "highway-fast-v0": {"vehicles_count": 20, "duration": 10},
    "merge-v0": {},
    "merge-v0/connected": {"neighbour_vehicles_connected_lanes": True},
}
SEEDS = (0, 1, 2)


def vehicle_states(env) -> list[tuple]:
    road = env.unwrapped.road
    return [
        (v.position.copy(), v.heading, v.speed, v.lane_index, v.crashed, getattr(v, "target_lane_index", None))
        for v in road.vehicles
    ]


def assert_same_states(stock: list[tuple], fast: list[tuple]) -> None:
    assert len(stock) == len(fast)
    for a, b in zip(stock, fast):
        assert np.array_equal(a[0], b[0]), (a, b)
        assert a[1:] == b[1:], (a, b)
        assert np.array_equal(np.float64(a[1]), np.float64(b[1])) and np.array_equal(a[2], b[2])


def make_pair(scenario: str):
    env_id = scenario.split("/")[0]
    config = SCENARIOS[scenario]
    return gym.make(env_id, config=config), gym.make(env_id, config=config)


def assert_same_step(stock_result: tuple, fast_result: tuple) -> None:
    (obs_s, reward_s, term_s, trunc_s, _), (obs_f, reward_f, term_f, trunc_f, _) = stock_result, fast_result
    assert np.array_equal(obs_s, obs_f)
    assert reward_s == reward_f and type(reward_s) is type(reward_f)
    assert (term_s, trunc_s) == (term_f, trunc_f)


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_whole_episodes_are_bit_identical(scenario: str) -> None:
    stock, fast = make_pair(scenario)
    lane_changes = crashes = 0
    for seed in SEEDS:
        obs_s, _ = stock.reset(seed=seed)
        obs_f, _ = fast.reset(seed=seed)
        enable_fast_simulation(fast.unwrapped.road)  # reset() builds a new road every episode
        assert isinstance(fast.unwrapped.road, FastRoad)
        assert np.array_equal(obs_s, obs_f)
        actions = np.random.default_rng(seed)
        done = False
        while not done:
            before = [v.lane_index for v in stock.unwrapped.road.vehicles]
            action = int(actions.integers(5))
            result_s, result_f = stock.step(action), fast.step(action)
            assert_same_step(result_s, result_f)
            assert_same_states(vehicle_states(stock), vehicle_states(fast))
            after = [v.lane_index for v in stock.unwrapped.road.vehicles]
            lane_changes += sum(a[:2] == b[:2] and a != b for a, b in zip(before, after))
            done = result_s[2] or result_s[3]
        crashes += sum(v.crashed for v in stock.unwrapped.road.vehicles)
    assert lane_changes > 0, "no lane change: the comparison would be vacuous"
    assert crashes > 0, "no crash: the collision path was not exercised"


def test_spawned_dropped_and_moved_vehicles_are_tracked() -> None:
    """A moving window of traffic: vehicles appear, vanish and are nudged in place between policy steps."""
    stock, fast = make_pair("highway-v0")
    stock.reset(seed=5)
    fast.reset(seed=5)
    enable_fast_simulation(fast.unwrapped.road)
    actions = np.random.default_rng(5)
    for step in range(6):
        for env in (stock, fast):
            road = env.unwrapped.road
            ego = env.unwrapped.vehicle
            farthest = max(road.vehicles[1:], key=lambda v: abs(v.position[0] - ego.position[0]))
            road.vehicles.remove(farthest)
            spawned = IDMVehicle.create_random(road)  # same np_random state in both envs
            if road is fast.unwrapped.road and step % 2 == 0:
                fast_vehicle(spawned)  # unconverted vehicles must work too
            road.vehicles.append(spawned)
            road.vehicles[1].position[1] += 0.25  # in-place mutation, outside act()
        ego_s, ego_f = stock.unwrapped.vehicle, fast.unwrapped.vehicle
        neighbours_s = stock.unwrapped.road.neighbour_vehicles(ego_s)
        neighbours_f = fast.unwrapped.road.neighbour_vehicles(ego_f)
        index_s = [stock.unwrapped.road.vehicles.index(v) if v else None for v in neighbours_s]
        index_f = [fast.unwrapped.road.vehicles.index(v) if v else None for v in neighbours_f]
        assert index_s == index_f
        action = int(actions.integers(5))
        assert_same_step(stock.step(action), fast.step(action))
        assert_same_states(vehicle_states(stock), vehicle_states(fast))
        if stock.unwrapped.vehicle.crashed:
            break


def test_neighbour_cache_sees_in_place_moves_outside_act() -> None:
    env = gym.make("highway-v0", config={"vehicles_count": 10})
    env.reset(seed=3)
    road = enable_fast_simulation(env.unwrapped.road)
    ego = env.unwrapped.vehicle
    front, _ = road.neighbour_vehicles(ego)
    assert front is not None
    front.position[0] = ego.position[0] - 3.0  # now behind the ego
    assert road.neighbour_vehicles(ego) == Road.neighbour_vehicles(road, ego)
    assert road.neighbour_vehicles(ego)[1] is front


@pytest.mark.parametrize("connected", [False, True])
def test_neighbours_match_stock_on_random_multi_segment_scenes(connected: bool) -> None:
    """Random placements with exact duplicates (ties), obstacles, a landmark, and every lane queried."""
    network = RoadNetwork()
    for i in range(2):
        network.add_lane("a", "b", StraightLane([0, 4 * i], [100, 4 * i]))
        network.add_lane("b", "c", StraightLane([100, 4 * i], [200, 4 * i]))
    network.add_lane("b", "c", SineLane([100, 10], [200, 10], 2.0, np.pi / 100, 0.0))
    network.add_lane("c", "d", StraightLane([200, 0], [400, 0]))
    network.add_lane("x", "a", StraightLane([-100, 0], [0, 0]))
    rng = np.random.default_rng(7)
    for trial in range(4):
        stock_road = Road(network, neighbour_vehicles_connected_lanes=connected)
        fast_road = FastRoad(copy.deepcopy(network), neighbour_vehicles_connected_lanes=connected)
        vehicles = [
            IDMVehicle(stock_road, [rng.uniform(-120, 420), rng.choice([0.0, 4.0, 10.0]) + rng.normal(0, 1.5)])
            for _ in range(30)
        ]
        vehicles += [IDMVehicle(stock_road, v.position.copy()) for v in vehicles[:6]]  # exact ties
        objects = [Obstacle(stock_road, [150.0, 4.0]), Landmark(stock_road, [60.0, 0.0])]
        stock_road.vehicles, fast_road.vehicles = vehicles, list(vehicles)
        stock_road.objects, fast_road.objects = objects, list(objects)
        for vehicle in vehicles:
            for lane_index in [None, *network.lanes_dict()]:
                expected = Road.neighbour_vehicles(stock_road, vehicle, lane_index)
                assert fast_road.neighbour_vehicles(vehicle, lane_index) == expected


def test_separating_axis_prefilter_only_skips_pairs_the_stock_test_ignores() -> None:
    from focalad_rl.envs.fast.road import _clearly_apart  # a white-box test of the fast layer

    road = Road(RoadNetwork.straight_road_network(3))
    rng = np.random.default_rng(11)
    skipped = 0
    for _ in range(3000):
        first = IDMVehicle(road, rng.uniform([0, -2], [12, 10]), rng.normal(0, 0.6), rng.uniform(0, 35))
        second = (Obstacle if rng.random() < 0.1 else IDMVehicle)(
            road, rng.uniform([0, -2], [12, 10]), rng.normal(0, 0.6), rng.uniform(0, 35)
        )
        if _clearly_apart(first, second, 0.1):
            skipped += 1
            intersecting, will_intersect, _ = first._is_colliding(second, 0.1)
            assert not intersecting and not will_intersect
    assert skipped > 500  # the filter does skip a useful share of close pairs


def test_clip_scalar_matches_np_clip_value_and_type() -> None:
    values = np.random.default_rng(0).normal(0, 2, 2000).tolist()
    values += [0.0, -0.0, 1.0, -1.0, float("nan"), float("inf"), -float("inf")]
    values += [np.float64(v) for v in values[:50]] + [3, np.int64(-2)]
    bounds = [(-1, 1), (0, 30), (-0.0, 0.0), (-np.pi / 4, np.pi / 4), (np.float64(-6.0), 6.0), (2, 1)]
    for lower, upper in bounds:
        for value in values:
            expected, got = np.clip(value, lower, upper), clip_scalar(value, lower, upper)
            assert type(expected) is type(got)
            assert np.array_equal(expected, got, equal_nan=True)
            assert np.signbit(expected) == np.signbit(got)


def test_axis_aligned_lanes_equal_stock_coordinates_and_closest_lane() -> None:
    lanes = {
        ("a", "b"): [StraightLane([0, 4 * i], [500, 4 * i]) for i in range(3)],
        ("b", "a"): [StraightLane([500, -4], [0, -4]), StraightLane([0, 30], [0, 300])],
        ("c", "d"): [StraightLane([0, 0], [300, 200])],  # rotated: stays stock
        ("d", "e"): [SineLane([100, 14.5], [180, 14.5], 3.25, np.pi / 80, np.pi / 2)],
        ("e", "f"): [CircularLane([50, 50], 20, 0, np.pi)],
    }
    stock_net, fast_net = RoadNetwork(), FastRoadNetwork()
    for (origin, destination), lane_list in lanes.items():
        for lane in lane_list:
            stock_net.add_lane(origin, destination, lane)
            fast_net.add_lane(origin, destination, copy.deepcopy(lane))
    rng = np.random.default_rng(1)
    signed_zeros = [[-0.0, -3.0], [-0.0, 3.0], [0.0, -0.0], [-0.0, -0.0], [500.0, -4.0], [-0.0, 4.0]]
    positions = np.concatenate([signed_zeros, rng.uniform(-50, 550, (1500, 2)), rng.normal(0, 1e-6, (50, 2))])
    headings = rng.uniform(-8, 8, len(positions))
    for position, heading in zip(positions, headings):
        for h in (heading, None):
            assert fast_net.get_closest_lane_index(position, h) == stock_net.get_closest_lane_index(position, h)
    assert type(fast_net.graph["a"]["b"][0]) is AxisAlignedStraightLane
    assert type(fast_net.graph["c"]["d"][0]) is StraightLane
    for stock_lane, fast_lane in zip(stock_net.lanes_list(), fast_net.lanes_list()):
        for position in positions[:300]:
            stock_coordinates = stock_lane.local_coordinates(position)
            fast_coordinates = fast_lane.local_coordinates(position)
            assert np.array_equal(stock_coordinates, fast_coordinates)
            assert np.signbit(stock_coordinates).tolist() == np.signbit(fast_coordinates).tolist()
        assert fast_lane.to_config()["class_path"] == stock_lane.to_config()["class_path"]


def test_fast_class_keeps_user_overrides() -> None:
    class CautiousVehicle(IDMVehicle):
        def acceleration(self, ego_vehicle, front_vehicle=None, rear_vehicle=None):
            return 0.5 * IDMVehicle.acceleration(self, ego_vehicle, front_vehicle, rear_vehicle)

    fast_cautious = fast_class(CautiousVehicle)
    assert fast_cautious.__name__ == "FastCautiousVehicle" and issubclass(fast_cautious, CautiousVehicle)
    assert fast_cautious.acceleration is CautiousVehicle.acceleration
    assert fast_cautious.act is not IDMVehicle.act  # the stock act it inherits is replaced
    assert fast_class(LinearVehicle).act is LinearVehicle.act
    assert fast_class(LinearVehicle).steering_control is LinearVehicle.steering_control
    assert fast_class(MDPVehicle).act is MDPVehicle.act
    assert fast_class(ControlledVehicle).steering_control is not ControlledVehicle.steering_control
    assert fast_class(fast_cautious) is fast_cautious and fast_class(CautiousVehicle) is fast_cautious


def test_fast_road_deepcopies_and_simplifies() -> None:
    env = gym.make("highway-v0", config={"vehicles_count": 10})
    env.reset(seed=0)
    road = enable_fast_simulation(env.unwrapped.road)
    road.neighbour_vehicles(env.unwrapped.vehicle)  # populate the cache before copying
    twin = copy.deepcopy(road)
    assert type(twin) is FastRoad and "_scene_snapshot" not in twin.__dict__
    for _ in range(3):
        for r in (road, twin):
            r.act()
            r.step(0.1)
    assert all(np.array_equal(a.position, b.position) for a, b in zip(road.vehicles, twin.vehicles))
    simplified = env.unwrapped.simplify()
    assert isinstance(simplified.road, FastRoad) and len(simplified.road.vehicles) >= 1
