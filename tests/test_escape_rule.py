"""The escape rule: the pretrained plan, moved one lane over when a car closes fast and a side lane is free and safe;
the pretrained plan itself otherwise. Scenes are a real env observation with its traffic replaced by placed cars."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import TINY

import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids)
from focalad_rl import scene as S
from focalad_rl.checkpoint import save_checkpoint
from focalad_rl.evaluation.escape_rule import EscapeRulePolicy, ego_lane_ttc
from focalad_rl.evaluation.policies import BASELINE_NAMES, FocalADPolicy, IDMPlannerPolicy, policy_from_spec
from focalad_rl.evaluation.protocol import BLOCKS
from focalad_rl.model import FocalAD
from focalad_rl.model.refinement import (
    LANE_CHANGE_TIME,
    LANE_OPTIONS,
    LANE_WIDTH,
    lane_availability,
    lane_gaps,
)

_TIMES = np.arange(1, S.PLAN_STEPS + 1) * S.POLICY_DT


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    model = FocalAD(TINY)
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny", model.eval())


@pytest.fixture(scope="module")
def road():
    """An observation of a three-lane road with the ego in the middle lane (both side lanes exist)."""
    env = gym.make("focalad/nominal-v0", config={"duration": 2.0})
    for seed in range(BLOCKS["validation"].closed_loop[0], BLOCKS["validation"].closed_loop[0] + 50):
        obs, _ = env.reset(seed=seed)
        scene = S.scene_from_observation(obs)
        if lane_availability(scene["map"], scene["map_valid"], scene["ego_status"]).all():
            return obs
    raise AssertionError("no validation seed put the ego between two lanes")


def placed(obs, cars):
    """``obs`` with its agents replaced by ``cars``: (x m ahead, lane -1/0/+1 (right/own/left), speed minus the
    ego's m/s), lengths 5 m, widths 2 m, same in every history frame."""
    out = {k: np.array(v, copy=True) for k, v in obs.items()}
    out["agents"][:] = 0.0
    out["agents_valid"][:] = 0
    speed, offset = float(obs["ego_status"][0]), float(obs["ego_status"][3])
    for i, (x, lane, relative) in enumerate(cars):
        out["agents"][i, :, :] = [x, lane * LANE_WIDTH - offset, 1.0, 0.0, speed + relative, 0.0, 5.0, 2.0]
        out["agents_valid"][i, :] = 1
    return out


def lane_shift(direction: float) -> np.ndarray:
    """[6] the lateral shift a lane change adds to the plan (refine_plan's smoothstep)."""
    u = np.minimum(_TIMES / LANE_CHANGE_TIME, 1.0)
    return direction * LANE_WIDTH * (3 * u**2 - 2 * u**3)


def test_changes_lane_when_a_car_closes_fast_from_behind_and_a_side_lane_is_free(road, checkpoint):
    obs = placed(road, [(-12.0, 0, 10.0)])  # bumper gap 7 m, closing 10 m/s: TTC 0.7 s
    assert ego_lane_ttc(lane_gaps(S.scene_from_observation(obs)))[1] == pytest.approx(0.7, abs=0.05)
    rule = EscapeRulePolicy(checkpoint, ttc=2.0)
    action = rule.act(obs)
    plan = FocalADPolicy(checkpoint).act(obs)
    assert LANE_OPTIONS[rule._lane] in ("left", "right")
    direction = 1.0 if LANE_OPTIONS[rule._lane] == "left" else -1.0
    np.testing.assert_allclose(action[0::2], plan[0::2], atol=1e-4)
    np.testing.assert_allclose(action[1::2] - plan[1::2], lane_shift(direction), atol=1e-4)
    # the car ahead in the left lane is nearer, so the rule takes the right lane, whose gap ahead is longer
    rule.reset()
    rule.act(placed(road, [(-12.0, 0, 10.0), (30.0, 1, 0.0)]))
    assert LANE_OPTIONS[rule._lane] == "right"


def test_keeps_its_lane_when_the_side_lanes_are_unsafe(road, checkpoint):
    obs = placed(road, [(-12.0, 0, 10.0), (0.0, 1, 0.0), (-8.0, -1, 6.0)])  # beside on the left, closing right
    np.testing.assert_allclose(EscapeRulePolicy(checkpoint).act(obs), FocalADPolicy(checkpoint).act(obs),
                               atol=1e-6)


def test_equals_the_pretrained_plan_when_nothing_closes(road, checkpoint):
    rule, plan = EscapeRulePolicy(checkpoint, ttc=2.0), FocalADPolicy(checkpoint)
    for cars in ([], [(40.0, 0, -2.0)], [(-20.0, 0, -3.0), (15.0, 1, 5.0)]):  # TTC 18 s ahead; opening gaps
        obs = placed(road, cars)
        np.testing.assert_array_equal(rule.act(obs), plan.act(obs))
        assert rule._lane == LANE_OPTIONS.index("keep")


def test_a_change_is_held_until_the_ego_crosses_then_paused(road, checkpoint):
    rule = EscapeRulePolicy(checkpoint, ttc=2.0, hold=3)
    chase = placed(road, [(-12.0, 0, 10.0)])
    first = rule.decide(S.scene_from_observation(chase))
    assert first != LANE_OPTIONS.index("keep")
    moved = dict(chase, ego_status=chase["ego_status"].copy())
    toward = 1.0 if LANE_OPTIONS[first] == "left" else -1.0
    moved["ego_status"][3] = 1.8 * toward  # 1.8 m toward the target lane (offset: ego minus lane centre, left +)
    assert rule.decide(S.scene_from_observation(placed(moved, [(-12.0, 0, 2.0)]))) == first  # no longer closing
    crossed = dict(moved, ego_status=moved["ego_status"].copy())
    crossed["ego_status"][3] = -2.2 * toward  # 0.4 m further: past the boundary, the offset is the new lane's
    keep = LANE_OPTIONS.index("keep")
    for _ in range(3):  # arrived, then a pause of ``hold`` decisions even with a car closing fast again
        assert rule.decide(S.scene_from_observation(placed(crossed, [(-12.0, 0, 10.0)]))) == keep
    assert rule.decide(S.scene_from_observation(placed(crossed, [(-12.0, 0, 10.0)]))) != keep


def test_escape_rule_and_idm_mobil_are_baselines_by_name():
    assert {"escape-rule", "idm-mobil-planner"} <= set(BASELINE_NAMES)
    rule = policy_from_spec("escape-rule")
    assert isinstance(rule, EscapeRulePolicy) and rule.name == "escape-rule"
    assert rule.checkpoint == "pretrained/focalad-highway"
    mobil = policy_from_spec("idm-mobil-planner")
    assert isinstance(mobil, IDMPlannerPolicy) and mobil.lane_change and mobil.name == "idm-mobil-planner"
    with pytest.raises(ValueError, match="ttc"):
        EscapeRulePolicy(ttc=0.0)


def test_an_abandoned_change_may_start_again_at_once(road, checkpoint):
    rule = EscapeRulePolicy(checkpoint, ttc=2.0, hold=3)
    keep = LANE_OPTIONS.index("keep")
    first = rule.decide(S.scene_from_observation(placed(road, [(-12.0, 0, 10.0), (30.0, 1, 0.0)])))
    assert LANE_OPTIONS[first] == "right"
    blocked = placed(road, [(-12.0, 0, 10.0), (0.0, -1, 0.0), (0.0, 1, 0.0)])  # a car moved in beside on each side
    assert rule.decide(S.scene_from_observation(blocked)) == keep  # abandoned
    assert rule.decide(S.scene_from_observation(placed(road, [(-12.0, 0, 10.0)]))) != keep  # no pause after that
