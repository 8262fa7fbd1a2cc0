"""Lane relation features and the in-lane leader, on hand-built scenes; the model options that read them."""

import math
from dataclasses import replace

import pytest
import torch
from conftest import TINY

from focalad_rl.lane_relation import (
    CUT_IN_NAMES,
    GAP_NAMES,
    MAX_GAP,
    MAX_INVERSE_TTC,
    REAR_RANGE,
    adjacent_rear,
    in_lane_leader,
    lane_relation,
    side_lane_cut_ins,
    side_lane_gaps,
)
from focalad_rl.losses.config import LossConfig
from focalad_rl.losses.imitation import imitation_loss, score_target
from focalad_rl.model import FocalAD
from focalad_rl.scene import AGENT_FEATURES, empty_scene


def agents(*rows):
    """[1, N, 8] current frames from (x, y, vx) rows, 5 x 2 m cars heading along x."""
    out = torch.zeros(1, len(rows), AGENT_FEATURES)
    for i, (x, y, vx) in enumerate(rows):
        out[0, i] = torch.tensor([x, y, 1.0, 0.0, vx, 0.0, 5.0, 2.0])
    return out


def example_scene(batch_size=2):
    """Ego at 25 m/s, a slower in-lane leader 20 m ahead (slot 0), a car in the next lane (slot 1), 3 lanes."""
    s = empty_scene((batch_size,), with_data=True)
    s["ego_hist"][..., 2], s["ego_hist"][..., 4], s["ego_hist"][..., 6:8] = 1.0, 25.0, torch.tensor([5.0, 2.0])
    s["ego_status"][:] = torch.tensor([25.0, 0.0, 0.0, 0.0, 0.0, 30.0])
    for slot, (x, y, vx) in enumerate([(20.0, 0.0, 20.0), (5.0, 4.0, 27.0)]):
        s["agents"][:, slot, :] = torch.tensor([x, y, 1.0, 0.0, vx, 0.0, 5.0, 2.0])
        s["agents_valid"][:, slot] = True
        s["agents_future"][:, slot, :, 0] = x + (vx - 25.0) * 0.5 * torch.arange(1, 13)
        s["agents_future"][:, slot, :, 1] = y
        s["agents_future_valid"][:, slot] = True
    s["ego_future"][..., 0] = 25.0 * 0.5 * torch.arange(1, 7)
    s["ego_future_valid"][:] = True
    for m in range(3):
        s["map"][:, m, :, 0] = torch.linspace(-30, 90, s["map"].shape[2])
        s["map"][:, m, :, 1] = (m - 1) * 4.0
        s["map"][:, m, :, 2] = 1.0
        s["map_valid"][:, m] = True
    return s


def status(speed=25.0, lane_offset=0.0):
    return torch.tensor([[speed, 0.0, 0.0, lane_offset, 0.0, 30.0]])


def test_features_of_a_closing_leader_a_neighbour_and_a_follower():
    a = agents((25.0, 0.3, 20.0), (15.0, 4.0, 25.0), (-20.0, 0.0, 30.0))
    present = torch.ones(1, 3, dtype=torch.bool)
    f = lane_relation(a, present, status(), torch.tensor([5.0]))[0]
    lane_dy, same_lane, gap, relative_vx, inverse_ttc = f.unbind(-1)
    assert same_lane.tolist() == [1.0, 0.0, 1.0]
    assert gap[0] * 30 == pytest.approx(20.0) and gap[2] * 30 == pytest.approx(-15.0)  # bumper gaps, m
    assert relative_vx[0] * 10 == pytest.approx(-5.0)
    assert inverse_ttc[0] == pytest.approx(5.0 / 20.0) and inverse_ttc[2] == pytest.approx(5.0 / 15.0)
    assert inverse_ttc[1] == 0.0  # no closing
    assert lane_dy[1] * 2 == pytest.approx(4.0)


def test_the_ego_lane_follows_the_lane_offset_and_absent_agents_are_zero():
    a = agents((20.0, -1.5, 25.0), (10.0, 0.0, 0.0))
    present = torch.tensor([[True, False]])
    # the ego sits 1.5 m left of its lane centre: the car at y = -1.5 is dead centre in the ego's lane
    f = lane_relation(a, present, status(lane_offset=1.5), torch.tensor([5.0]))[0]
    assert f[0, 0] == pytest.approx(0.0) and f[0, 1] == 1.0
    assert torch.all(f[1] == 0)
    assert lane_relation(agents((6.0, 0.0, 0.0)), torch.ones(1, 1, dtype=torch.bool), status(),
                         torch.tensor([5.0]))[0, 0, 4] == MAX_INVERSE_TTC  # 1 m gap, 25 m/s closing: clipped


def test_side_lane_gaps_are_the_nearest_cars_ahead_and_behind_per_lane():
    # own lane: a slower car 25 m ahead and a nearer, faster one 15 m ahead (its centre 0.5 m off); left lane: a
    # faster car 10 m behind and a far one 60 m behind; right lane: empty; an absent agent right beside the ego
    a = agents((25.0, 0.0, 20.0), (15.0, 0.5, 30.0), (-10.0, 4.0, 30.0), (-60.0, 3.5, 10.0), (1.0, -4.0, 0.0))
    present = torch.tensor([[True, True, True, True, False]])
    gaps = dict(zip(GAP_NAMES, side_lane_gaps(a, present, status(), torch.tensor([5.0]))[0].tolist()))
    assert gaps["own_front_gap"] * 30 == pytest.approx(10.0)  # bumper gap 15 − 5 m to the nearer car
    assert gaps["own_front_closing"] * 10 == pytest.approx(-5.0)  # it pulls away: the gap opens
    assert gaps["left_rear_gap"] * 30 == pytest.approx(5.0)
    assert gaps["left_rear_closing"] * 10 == pytest.approx(5.0)  # faster from behind: closing
    assert gaps["own_rear_gap"] == gaps["left_front_gap"] == MAX_GAP and gaps["own_rear_closing"] == 0.0
    assert all(gaps[f"right_{side}_{what}"] == (MAX_GAP if what == "gap" else 0.0)
               for side in ("front", "rear") for what in ("gap", "closing"))  # the absent agent is not seen
    # the ego 3 m right of its lane centre (lane offset −3): a car at y = 3 is dead centre in the ego's lane
    shifted = side_lane_gaps(agents((20.0, 3.0, 25.0)), torch.ones(1, 1, dtype=torch.bool),
                             status(lane_offset=-3.0), torch.tensor([5.0]))[0]
    assert shifted[GAP_NAMES.index("own_front_gap")] * 30 == pytest.approx(15.0)


def test_side_lane_cut_ins_read_how_far_and_how_fast_a_next_lane_car_moves_into_the_ego_lane():
    # right lane: a car 20 m ahead, 1 m off its centre toward the ego and moving left at 4 m/s (a merge), and a
    # farther one ahead that does not count; left lane: a car 8 m behind drifting away (left) at 1 m/s
    a = agents((20.0, -3.0, 15.0), (50.0, -4.0, 15.0), (-8.0, 4.5, 25.0))
    a[0, 0, 5], a[0, 2, 5] = 4.0, 1.0
    cut_ins = dict(zip(CUT_IN_NAMES, side_lane_cut_ins(a, torch.ones(1, 3, dtype=torch.bool), status(),
                                                       torch.tensor([5.0]))[0].tolist()))
    assert cut_ins["right_front_drift"] == pytest.approx(0.5) and cut_ins["right_front_approach"] == pytest.approx(0.4)
    assert cut_ins["left_rear_drift"] == pytest.approx(-0.25) and cut_ins["left_rear_approach"] == pytest.approx(-0.1)
    assert cut_ins["left_front_drift"] == cut_ins["right_rear_approach"] == 0.0  # empty sides read 0
    # a merging car beside an ego heading 0.1 rad left of its lane: lane-frame speed vx sin h + vy cos h
    beside = agents((2.0, -3.0, 15.0))
    beside[0, 0, 5] = 4.0
    tilted = side_lane_cut_ins(beside, torch.ones(1, 1, dtype=torch.bool),
                               torch.tensor([[25.0, 0.0, 0.0, 0.0, 0.1, 30.0]]), torch.tensor([5.0]))[0]
    lateral = 15.0 * math.sin(0.1) + 4.0 * math.cos(0.1)
    assert tilted[CUT_IN_NAMES.index("right_front_approach")] == pytest.approx(lateral / 10, rel=1e-5)


def test_in_lane_leader_is_the_nearest_car_ahead_in_the_lane_within_range():
    a = agents((40.0, 0.2, 20.0), (25.0, 0.0, 20.0), (12.0, 4.0, 20.0), (-10.0, 0.0, 20.0), (90.0, 0.0, 10.0))
    present = torch.ones(1, 5, dtype=torch.bool)
    assert in_lane_leader(a, present, status(), torch.tensor([5.0]))[0].tolist() == [False, True, False, False,
                                                                                     False]
    far = agents((90.0, 0.0, 10.0))
    assert not in_lane_leader(far, torch.ones(1, 1, dtype=torch.bool), status(), torch.tensor([5.0])).any()


@pytest.mark.parametrize("use_elai", [True, False])
def test_model_options_run_and_the_old_layout_is_the_default(use_elai):
    scene = example_scene(batch_size=3)
    model = FocalAD(replace(TINY, lane_features=True, plan_attention=True, use_elai=use_elai)).eval()
    out = model(scene)
    assert out["plan_traj"].shape == (3, 6, 6, 2) and torch.isfinite(out["plan_traj"]).all()
    default = FocalAD(TINY)
    assert default.planner.plan_attention is None
    assert default.encoder.agent_encoder.net.fc1.in_features < model.encoder.agent_encoder.net.fc1.in_features


def test_plan_attention_lets_the_plan_depend_on_an_agent_it_did_not_see_before():
    torch.manual_seed(0)
    scene = example_scene(batch_size=1)
    model = FocalAD(replace(TINY, lane_features=True, plan_attention=True)).eval()
    moved = scene.clone()
    moved["agents"][0, 0, -1, 0] += 10.0
    with torch.no_grad():
        assert not torch.allclose(model(scene)["plan_traj"], model(moved)["plan_traj"])


def test_score_target_adds_the_leader():
    scene = example_scene(batch_size=2)
    target = score_target(scene, "critical_or_leader")
    assert torch.all(target >= scene["critical"]) and target[:, 0].tolist() == [1.0, 1.0]  # slot 0 leads
    assert target[:, 1].tolist() == [0.0, 0.0]
    loss = imitation_loss(FocalAD(TINY)(scene), scene,
                          LossConfig(score=1.0, score_target="critical_or_leader"))
    assert torch.isfinite(loss["total"]) and loss["score"] > 0


def test_adjacent_rear_is_the_nearest_car_behind_in_each_next_lane_within_range():
    a = agents((-12.0, 4.0, 28.0),    # left lane, behind: the nearest there
               (-25.0, 4.0, 30.0),    # left lane, farther behind
               (-8.0, -4.0, 26.0),    # right lane, behind
               (10.0, 4.0, 25.0),     # left lane, ahead: not behind
               (-6.0, 0.0, 25.0),     # own lane, behind: not a next lane
               (-10.0, 8.0, 25.0),    # two lanes left
               (-(REAR_RANGE + 9.0), -4.0, 30.0))  # right lane, out of range (bumper gap > REAR_RANGE)
    present = torch.ones(1, 7, dtype=torch.bool)
    rear = adjacent_rear(a, present, status(), torch.tensor([5.0]))
    assert rear[0].tolist() == [True, False, True, False, False, False, False]
    present[0, 0] = False  # the nearest is gone: the next one behind takes its place
    assert adjacent_rear(a, present, status(), torch.tensor([5.0]))[0].tolist()[:3] == [False, True, True]


def test_score_target_adds_the_car_behind_in_the_next_lane():
    scene = example_scene(batch_size=2)
    scene["agents"][:, 1, -1, 0] = -6.0  # the next-lane car drops 6 m behind the ego
    with_rear = score_target(scene, "critical_leader_or_rear")
    assert with_rear[:, 0].tolist() == [1.0, 1.0] and with_rear[:, 1].tolist() == [1.0, 1.0]
    assert score_target(scene, "critical_or_leader")[:, 1].tolist() == [0.0, 0.0]
    loss = imitation_loss(FocalAD(TINY)(scene), scene, LossConfig(score=1.0, score_target="critical_leader_or_rear"))
    assert torch.isfinite(loss["total"]) and loss["score"] > 0


def test_lane_following_prior_steers_back_into_the_lane():
    from focalad_rl.model.decoder import lane_following_prior

    times = torch.arange(1, 7) * 0.5
    ego = torch.tensor([[0.0, 0.0, 1.0, 0.0, 20.0, 0.0, 5.0, 2.0]])
    straight = lane_following_prior(ego, status(speed=20.0), times)[0]
    assert torch.allclose(straight[:, 0], 20.0 * times) and torch.all(straight[:, 1] == 0)
    # the car has turned 0.1 rad right of its lane: the lane runs to the left in the ego frame
    turned = lane_following_prior(ego, torch.tensor([[20.0, 0.0, 0.0, 0.0, -0.1, 30.0]]), times)[0]
    assert float(turned[-1, 1]) == pytest.approx(math.tan(0.1) * 60.0, rel=1e-5)
    # 1 m left of the centre: back to y = -1 within 2 s, and no sideways jump at the start
    offset = lane_following_prior(ego, status(speed=20.0, lane_offset=1.0), times)[0]
    assert offset[3:, 1].tolist() == pytest.approx([-1.0] * 3) and abs(offset[0, 1]) < 0.2
