"""Closed-loop metrics on hand-computed cases: Wilson intervals, comfort, driving score, per-scenario table."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from focalad_rl.metrics import (
    EpisodeRecord,
    closed_loop_table,
    collision_increase_factor,
    comfort_fraction,
    comfortable_steps,
    driving_score,
    efficiency,
    format_closed_loop_table,
    rate_with_interval,
    route_completion,
    scenario_abilities,
    trajectory_kinematics,
    wilson_interval,
)

# ---------------------------------------------------------------- Wilson interval


def test_wilson_interval_known_values():
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    # k = 0: the lower bound is exactly 0 and the upper is z² / (n + z²)
    low, high = wilson_interval(0, 10)
    assert low == 0.0 and high == pytest.approx(1.96**2 / (10 + 1.96**2), abs=1e-4)
    low, high = wilson_interval(10, 10)
    assert high == 1.0 and low == pytest.approx(1 - 1.96**2 / (10 + 1.96**2), abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)  # no episodes: no information
    assert wilson_interval(1, 2, z=0.0) == (0.5, 0.5)


def test_wilson_interval_rejects_impossible_counts():
    with pytest.raises(ValueError):
        wilson_interval(3, 2)
    with pytest.raises(ValueError):
        wilson_interval(-1, 2)


def test_rate_with_interval():
    r = rate_with_interval(5, 10)
    assert r["rate"] == 0.5 and r["n"] == 10 and r["events"] == 5
    assert r["ci"] == pytest.approx([0.2366, 0.7634], abs=1e-4)
    assert math.isnan(rate_with_interval(0, 0)["rate"])


# ---------------------------------------------------------------- progress, efficiency, driving score


def test_route_completion_and_efficiency():
    assert route_completion(150.0, 200.0) == 0.75
    assert route_completion(250.0, 200.0) == 1.0  # beyond the expert's distance still counts as complete
    assert route_completion(-5.0, 200.0) == 0.0
    assert math.isnan(route_completion(10.0, 0.0))
    assert efficiency(30.0, 20.0) == 1.5
    assert math.isnan(efficiency(30.0, 0.0))


def test_driving_score_multiplies_penalties_per_instance():
    assert driving_score(0.8, {"collision_vehicle": 1}) == pytest.approx(0.48)  # CARLA: 0.6 per vehicle crash
    assert driving_score(1.0, {"collision_vehicle": 2, "red_light": 1}) == pytest.approx(0.6**2 * 0.7)
    assert driving_score(0.5, {}) == 0.5
    assert driving_score(1.0, {"off_road": 1}, penalties={"off_road": 0.5}) == 0.5  # configurable
    assert driving_score(1.0, {"lane_invasion": 0}) == 1.0  # zero counts need no penalty
    with pytest.raises(KeyError, match="lane_invasion"):
        driving_score(1.0, {"lane_invasion": 1})


def test_increase_factor_handles_a_zero_nominal_rate():
    assert collision_increase_factor(0.10, 0.02) == pytest.approx(5.0)
    assert collision_increase_factor(0.10, 0.0) == math.inf
    assert math.isnan(collision_increase_factor(0.0, 0.0))


# ---------------------------------------------------------------- comfort

DT = 0.1


def test_constant_speed_straight_line_is_fully_comfortable():
    t = np.arange(40) * DT
    trajectory = np.stack([20.0 * t, np.zeros_like(t), np.zeros_like(t)], axis=-1)
    assert comfort_fraction(trajectory, DT) == 1.0
    assert comfort_fraction(trajectory[:, :2], DT) == 1.0  # heading from the velocity


def test_hard_braking_is_uncomfortable():
    t = np.arange(40) * DT
    trajectory = np.stack([20.0 * t - 3.0 * t**2, np.zeros_like(t), np.zeros_like(t)], axis=-1)  # -6 m/s²
    k = trajectory_kinematics(trajectory, DT)
    np.testing.assert_allclose(k["longitudinal_acceleration"][2:-2], -6.0, atol=1e-9)
    assert not comfortable_steps(trajectory, DT)[2:-2].any()  # below Bench2Drive's -4.05 m/s²


def _circle(radius, speed, steps=60):
    w = speed / radius
    t = np.arange(steps) * DT
    return np.stack([radius * np.sin(w * t), radius * (1 - np.cos(w * t)), w * t], axis=-1)  # left turn


def test_lateral_acceleration_and_yaw_rate_on_a_left_turn():
    k = trajectory_kinematics(_circle(100.0, 10.0), DT)
    inner = slice(3, -3)
    np.testing.assert_allclose(k["lateral_acceleration"][inner], 1.0, rtol=1e-2)  # v²/r, left positive
    np.testing.assert_allclose(k["yaw_rate"][inner], 0.1, rtol=1e-9)
    assert comfortable_steps(_circle(100.0, 10.0), DT)[inner].all()
    # r = 10 m at 10 m/s: 10 m/s² lateral and 1 rad/s yaw rate, both over the thresholds (4.89, 0.95)
    assert not comfortable_steps(_circle(10.0, 10.0), DT)[inner].any()


def test_comfort_fraction_is_batched():
    straight = np.stack([np.arange(40) * 2.0, np.zeros(40), np.zeros(40)], axis=-1)
    tight = _circle(10.0, 10.0, steps=40)
    shares = comfort_fraction(np.stack([straight, tight]), DT)
    assert shares.shape == (2,) and shares[0] == 1.0 and shares[1] < 0.2


# ---------------------------------------------------------------- records and the per-scenario table


def _record(scenario, collided, seed=0, **kw):
    base = {"scenario": scenario, "seed": seed, "collided": collided,
            "progress_m": 150.0 if collided else 200.0, "route_m": 200.0, "mean_speed": 20.0,
            "traffic_speed": 25.0, "comfort_fraction": 0.9}
    return {**base, **kw}


def test_episode_record_from_dict_keeps_unknown_keys_and_requires_the_rest():
    r = EpisodeRecord.from_dict(_record("cut-in", True, steps=40))
    assert r.extra == {"steps": 40}
    assert not r.success and not r.is_completed
    assert r.route_completion == 0.75 and r.efficiency == 0.8
    assert r.driving_score() == pytest.approx(0.75 * 0.6)
    with pytest.raises(KeyError, match="route_m"):
        EpisodeRecord.from_dict({k: v for k, v in _record("nominal", False).items() if k != "route_m"})


def test_success_needs_completion_without_collision():
    assert EpisodeRecord.from_dict(_record("nominal", False)).success
    assert not EpisodeRecord.from_dict(_record("nominal", False, completed=False)).success  # timed out early
    assert not EpisodeRecord.from_dict(_record("nominal", False, off_road=True)).success


def test_failure_is_any_ending_but_the_time_limit():
    records = [_record("merge", False, seed=0), _record("merge", True, seed=1),
               _record("merge", False, seed=2, off_road=True, completed=False),
               _record("merge", False, seed=3, completed=False)]  # terminated for another reason
    assert [EpisodeRecord.from_dict(r).failure for r in records] == [False, True, True, True]
    merge = closed_loop_table(records)["scenarios"]["merge"]
    assert merge["failure"]["events"] == 3 and merge["failure"]["ci"] == pytest.approx(list(wilson_interval(3, 4)))
    assert merge["collision"]["events"] == 1 and merge["off_road"]["events"] == 1
    assert merge["success"]["rate"] == pytest.approx(1 - merge["failure"]["rate"])


def _records():
    nominal = [_record("nominal", c, seed=i) for i, c in enumerate([True, False, False, False])]
    cut_in = [_record("cut-in", c, seed=i) for i, c in enumerate([True, True, False, False])]
    brake = [_record("sudden-brake", False, seed=i) for i in range(2)]
    return nominal + cut_in + brake


def test_closed_loop_table_per_scenario_and_pooled():
    table = closed_loop_table(_records())
    json.dumps(table, allow_nan=False)  # strict JSON: no NaN / Infinity
    assert list(table["scenarios"]) == ["cut-in", "nominal", "sudden-brake"]
    nominal = table["scenarios"]["nominal"]
    assert nominal["n"] == 4
    assert nominal["collision"]["rate"] == 0.25
    assert nominal["collision"]["ci"] == pytest.approx(list(wilson_interval(1, 4)))
    assert nominal["success"]["rate"] == 0.75
    assert nominal["route_completion"] == pytest.approx((0.75 + 3 * 1.0) / 4)
    assert nominal["efficiency"] == pytest.approx(0.8)
    assert nominal["comfort"] == pytest.approx(0.9)
    assert nominal["driving_score"] == pytest.approx((0.75 * 0.6 + 3 * 1.0) / 4)
    assert table["adversarial"]["n"] == 6 and table["adversarial"]["collision"]["rate"] == pytest.approx(2 / 6)
    assert table["all"]["n"] == 10
    assert table["collision_increase_factor"] == pytest.approx((2 / 6) / 0.25)
    assert table["abilities"] == pytest.approx({"cut-in": 0.5, "sudden-brake": 1.0, "mean": 0.75})


def test_increase_factor_is_none_in_the_table_when_nominal_never_collides():
    records = [_record("nominal", False), _record("cut-in", True)]
    table = closed_loop_table(records)
    assert table["collision_increase_factor"] is None  # inf: nominal rate is 0
    assert closed_loop_table([_record("cut-in", True)])["collision_increase_factor"] is None  # no nominal runs


def test_scenario_abilities_can_include_nominal():
    abilities = scenario_abilities(_records(), exclude=())
    assert abilities["nominal"] == 0.75 and abilities["mean"] == pytest.approx((0.5 + 0.75 + 1.0) / 3)


def test_closed_loop_table_formatting():
    text = format_closed_loop_table(closed_loop_table(_records()))
    lines = text.splitlines()
    assert lines[0].startswith("| Scenario | n | Failure (%) [95% CI] | Collision (%) [95% CI] | Off-road (%)")
    nominal = next(line for line in lines if line.startswith("| nominal"))
    low, high = wilson_interval(1, 4)
    assert f"25.0 [{100 * low:.1f}, {100 * high:.1f}]" in nominal
    assert "Collision increase factor (adversarial / nominal): 1.33x" in text
    assert "mean ability: 75.0 %" in text
    assert "| all | 10 |" in text


def test_the_end_of_the_road_completes_an_episode_and_other_endings_fail():
    done = EpisodeRecord.from_dict(_record("stock-merge", False, completed=True, ending="end_of_road"))
    assert done.success and not done.failure and done.ending == "end_of_road"
    crashed = EpisodeRecord.from_dict(_record("stock-merge", True, completed=False, ending="collision"))
    assert crashed.failure
    with pytest.raises(ValueError, match="'finished' is not one of time_limit"):
        EpisodeRecord.from_dict(_record("stock-merge", False, ending="finished"))
    summary = closed_loop_table([done, crashed, _record("stock-merge", False, completed=True)])["all"]
    assert summary["endings"] == {"end_of_road": 1, "collision": 1}  # the record without an ending is not counted


def test_stock_reward_is_a_column_only_where_a_record_has_one():
    stock = [_record("stock-highway", False, reward=30.0, stock_reward=20.0),
             _record("stock-highway", True, reward=10.0, stock_reward=5.0)]
    table = closed_loop_table(stock + [_record("nominal", False, reward=25.0)])
    assert table["scenarios"]["stock-highway"]["stock_reward"] == 12.5
    assert table["scenarios"]["stock-highway"]["reward"] == 20.0 and table["all"]["reward"] == 65.0 / 3
    assert "stock_reward" not in table["scenarios"]["nominal"]
    lines = format_closed_loop_table(table).splitlines()
    assert lines[0].endswith("| DS | Reward | Stock reward |")
    assert next(line for line in lines if line.startswith("| stock-highway")).endswith("| 20.00 | 12.50 |")
    assert next(line for line in lines if line.startswith("| nominal")).endswith("| 25.00 | – |")
    assert "Stock reward" not in format_closed_loop_table(closed_loop_table(_records()))


def test_episode_ending_puts_a_collision_first_and_tells_the_terminations_apart():
    from focalad_rl.metrics.episode_metrics import COMPLETING_ENDINGS, ENDINGS, episode_ending

    cases = {  # (terminated, crashed, on_road, end_of_road) -> ending
        (True, True, False, True): "collision",      # a crash off the road, at the road's end: still a collision
        (False, True, True, False): "collision",     # crashed on the last step before the time limit
        (False, False, True, False): "time_limit",
        (True, False, True, True): "end_of_road",
        (True, False, False, False): "off_road",
        (True, False, True, False): "terminated",    # any other ending of the env's own
    }
    for args, ending in cases.items():
        assert episode_ending(*args) == ending and ending in ENDINGS
    assert {episode_ending(*a) for a in cases} & set(COMPLETING_ENDINGS) == {"time_limit", "end_of_road"}
