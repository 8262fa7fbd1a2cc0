"""Open-loop metrics on hand-computed cases: boxes, planning L2 / collision, motion minADE / minFDE / MR / EPA."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from focalad_rl.metrics import (
    box_corners,
    boxes_intersect,
    ego_boxes,
    format_motion_table,
    format_planning_table,
    greedy_match,
    motion_errors,
    motion_metrics,
    motion_sums,
    planning_errors,
    planning_metrics,
    planning_sums,
    scene_motion_sums,
    yaw_from_trajectory,
)

# ---------------------------------------------------------------- boxes


def test_box_corners_axis_aligned_and_rotated():
    corners = box_corners([1.0, 2.0, 0.0, 4.0, 2.0])
    np.testing.assert_allclose(corners, [[3, 3], [-1, 3], [-1, 1], [3, 1]])
    turned = box_corners([0.0, 0.0, math.pi / 2, 4.0, 2.0])  # length now along +y
    np.testing.assert_allclose(turned, [[-1, 2], [-1, -2], [1, -2], [1, 2]], atol=1e-12)


def _corner_touching_square(shift=(0.0, 0.0)):
    """A 2 m square at 30° whose rear-right corner sits on the 4x2 box's front-left corner (2, 1), plus shift."""
    heading = math.pi / 6
    forward = np.array([math.cos(heading), math.sin(heading)])
    left = np.array([-math.sin(heading), math.cos(heading)])
    centre = np.array([2.0, 1.0]) + forward + left + np.asarray(shift)
    return [centre[0], centre[1], heading, 2.0, 2.0]


def test_rotated_boxes_touching_at_a_corner_intersect_but_1cm_apart_do_not():
    base = [0.0, 0.0, 0.0, 4.0, 2.0]
    assert boxes_intersect(base, _corner_touching_square())
    assert not boxes_intersect(base, _corner_touching_square((0.0, 0.01)))
    assert not boxes_intersect(base, _corner_touching_square((0.01, 0.0)))
    assert boxes_intersect(base, _corner_touching_square((-0.01, -0.01)))


def test_separation_found_only_on_the_rotated_boxes_axis():
    base = [0.0, 0.0, 0.0, 4.0, 2.0]
    diagonal = np.array([1.0, 1.0]) / math.sqrt(2)

    def thin_bar(t):  # 4 m x 0.2 m bar across the corner's diagonal, t metres out along it
        c = np.array([2.0, 1.0]) + t * diagonal
        return [c[0], c[1], -math.pi / 4, 4.0, 0.2]

    # axis-aligned bounds overlap at t = 0.2, yet the bar's own "left" axis separates the two
    assert not boxes_intersect(base, thin_bar(0.2))
    assert boxes_intersect(base, thin_bar(0.05))


def test_boxes_intersect_broadcasts_over_batches():
    ego = np.array([[0.0, 0.0, 0.0, 4.0, 2.0]])[:, None, :]  # [1, 1, 5]
    others = np.array([[[3.9, 0, 0, 4, 2], [4.1, 0, 0, 4, 2], [0, 2.0, 0, 4, 2], [0, 2.1, 0.0, 4, 2]]])
    np.testing.assert_array_equal(boxes_intersect(ego, others), [[True, False, True, False]])


# ---------------------------------------------------------------- yaw and ego boxes


def test_yaw_from_trajectory_differences_keeps_previous_yaw_on_tiny_steps():
    xy = np.array([[1.0, 0.0], [1.0, 1.0], [1.0, 1.005], [0.0, 1.005]])
    np.testing.assert_allclose(yaw_from_trajectory(xy), [0.0, math.pi / 2, math.pi / 2, math.pi])
    standing = np.zeros((3, 2))  # no motion at all: yaw starts at 0 and stays
    np.testing.assert_allclose(yaw_from_trajectory(standing), [0.0, 0.0, 0.0])
    left_first = np.array([[0.0, 2.0], [0.0, 2.0]])  # first step from the origin
    np.testing.assert_allclose(yaw_from_trajectory(left_first), [math.pi / 2, math.pi / 2])


def test_ego_box_is_sparsedrive_size_moved_half_a_metre_along_yaw():
    boxes = ego_boxes(np.array([[0.0, 3.0]]))  # heading +y
    np.testing.assert_allclose(boxes[0], [0.0, 3.5, math.pi / 2, 4.084, 1.85], atol=1e-12)


# ---------------------------------------------------------------- planning

STRAIGHT = np.stack([5.0 * np.arange(1, 7), np.zeros(6)], axis=-1)  # 10 m/s along +x, [6, 2]


def _no_agents(batch):
    return np.zeros((batch, 1, 12, 5)), np.zeros((batch, 1, 12), bool)


def test_l2_known_offsets_and_the_two_conventions():
    offsets = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    gt = STRAIGHT[None]
    plan = gt + np.stack([np.zeros(6), offsets], axis=-1)[None]
    agents, agents_valid = _no_agents(1)
    valid = np.ones((1, 6), bool)
    stp3 = planning_metrics(plan, gt, valid, agents, agents_valid, convention="stp3")
    uniad = planning_metrics(plan, gt, valid, agents, agents_valid, convention="uniad")
    # stp3: mean of steps up to T; uniad: the step at T
    assert stp3["l2_1s"] == pytest.approx(0.15)
    assert stp3["l2_2s"] == pytest.approx(0.25)
    assert stp3["l2_3s"] == pytest.approx(0.35)
    assert stp3["l2_avg"] == pytest.approx(0.25)
    assert uniad["l2_1s"] == pytest.approx(0.2)
    assert uniad["l2_2s"] == pytest.approx(0.4)
    assert uniad["l2_3s"] == pytest.approx(0.6)
    assert uniad["l2_avg"] == pytest.approx(0.4)
    assert set(stp3) == {f"{m}_{h}" for m in ("l2", "collision") for h in ("1s", "2s", "3s", "avg")}
    assert stp3["collision_avg"] == 0.0


def test_l2_ignores_invalid_steps_and_takes_heading_column():
    gt = np.concatenate([STRAIGHT, np.zeros((6, 1))], axis=-1)[None].repeat(2, axis=0)  # [2, 6, 3]
    plan = gt[..., :2].copy()
    plan[0, :, 1] += 1.0
    plan[1, 5, 1] += 100.0  # far off, but only at a step that is not valid
    valid = np.ones((2, 6), bool)
    valid[1, 5] = False
    agents, agents_valid = _no_agents(2)
    m = planning_metrics(plan, gt, valid, agents, agents_valid, convention="uniad")
    assert m["l2_1s"] == pytest.approx(0.5)
    assert m["l2_3s"] == pytest.approx(1.0)  # step 6 only from sample 0


def _parked_car_at(x):
    """One stationary 4 m x 2 m car at (x, 0) for all 12 steps: [1, 1, 12, 5] boxes and validity."""
    boxes = np.tile(np.array([x, 0.0, 0.0, 4.0, 2.0]), (1, 1, 12, 1))
    return boxes, np.ones((1, 1, 12), bool)


def test_plan_collides_at_step_three_only():
    agents, agents_valid = _parked_car_at(15.5)  # the plan's 3rd point is x = 15 (box centre 15.5)
    gt = STRAIGHT[None] + np.array([0.0, 10.0])  # GT ego drives a lane far to the left
    valid = np.ones((1, 6), bool)
    errors = planning_errors(STRAIGHT[None], gt, valid, agents, agents_valid)
    np.testing.assert_array_equal(errors["collision"][0], [False, False, True, False, False, False])
    stp3 = planning_metrics(STRAIGHT[None], gt, valid, agents, agents_valid, convention="stp3")
    assert stp3["collision_1s"] == 0.0
    assert stp3["collision_2s"] == pytest.approx(1 / 4)  # one of steps 1-4
    assert stp3["collision_3s"] == pytest.approx(1 / 6)
    assert stp3["collision_avg"] == pytest.approx((0 + 1 / 4 + 1 / 6) / 3)
    # UniAD reads only steps 2, 4 and 6, so it never sees this collision
    uniad = planning_metrics(STRAIGHT[None], gt, valid, agents, agents_valid, convention="uniad")
    assert uniad["collision_1s"] == uniad["collision_2s"] == uniad["collision_3s"] == 0.0


def test_invalid_agent_steps_do_not_collide():
    agents, agents_valid = _parked_car_at(15.5)
    agents_valid[..., 2] = False
    errors = planning_errors(STRAIGHT[None], STRAIGHT[None] + [0, 10], np.ones((1, 6), bool), agents,
                             agents_valid)
    assert not errors["collision"].any()


def test_step_where_gt_ego_collides_is_excluded():
    agents, agents_valid = _parked_car_at(15.5)
    agents = agents.repeat(2, axis=0)
    agents_valid = agents_valid.repeat(2, axis=0)
    plan = STRAIGHT[None].repeat(2, axis=0)
    gt = plan.copy()
    gt[1, :, 1] = 10.0  # sample 0: GT ego hits the car too (annotation noise); sample 1: GT is free
    valid = np.ones((2, 6), bool)
    errors = planning_errors(plan, gt, valid, agents, agents_valid)
    np.testing.assert_array_equal(errors["gt_collision"][:, 2], [True, False])
    np.testing.assert_array_equal(errors["collision"][:, 2], [False, True])
    sums = planning_sums(errors)
    assert sums.per_step("all")["collision"][2] == pytest.approx(1 / 2)  # SparseDrive: over all samples
    assert sums.per_step("gt_free")["collision"][2] == pytest.approx(1.0)  # over GT-free samples only


def test_sums_over_batches_equal_one_big_batch():
    rng = np.random.default_rng(0)
    plan = rng.normal(size=(5, 6, 2)) * 3 + STRAIGHT
    gt = STRAIGHT[None].repeat(5, axis=0)
    valid = rng.random((5, 6)) > 0.3
    agents = np.concatenate([rng.normal(size=(5, 4, 12, 2)) * 6 + [15, 0], rng.normal(size=(5, 4, 12, 1)),
                             np.full((5, 4, 12, 2), [4.0, 2.0])], axis=-1)
    agents_valid = rng.random((5, 4, 12)) > 0.2
    whole = planning_sums(planning_errors(plan, gt, valid, agents, agents_valid))
    parts = [planning_sums(planning_errors(plan[s], gt[s], valid[s], agents[s], agents_valid[s]))
             for s in (slice(0, 2), slice(2, 5))]
    merged = parts[0] + parts[1]
    for convention in ("stp3", "uniad"):
        a, b = whole.metrics(convention), merged.metrics(convention)
        assert a == pytest.approx(b, nan_ok=True)


def test_planning_metrics_accepts_torch_tensors():
    agents, agents_valid = _parked_car_at(15.5)
    args = (STRAIGHT[None], STRAIGHT[None] + [0, 10], np.ones((1, 6), bool), agents, agents_valid)
    from_numpy = planning_metrics(*args)
    from_torch = planning_metrics(*(torch.as_tensor(a) for a in args))
    assert from_numpy == pytest.approx(from_torch)


def test_unknown_convention_is_rejected():
    agents, agents_valid = _no_agents(1)
    with pytest.raises(ValueError, match="convention"):
        planning_metrics(STRAIGHT[None], STRAIGHT[None], np.ones((1, 6), bool), agents, agents_valid,
                         convention="nuplan")


# ---------------------------------------------------------------- motion


def _two_mode_example():
    """Two agents, 2 modes, 4 steps; agent 1 is valid for its first 2 steps only."""
    gt = np.zeros((2, 4, 5))
    gt[:, :, 0] = np.arange(1, 5)
    valid = np.array([[True, True, True, True], [True, True, False, False]])
    pred = np.repeat(gt[:, None, :, :2], 2, axis=1).copy()  # [2 agents, 2 modes, 4, 2]
    pred[0, 0, :, 1] += 1.0  # agent 0 mode 0: 1 m off everywhere → ADE 1, FDE 1, max 1
    pred[0, 1, 3, 1] += 3.0  # agent 0 mode 1: exact, then 3 m off at the end → ADE 0.75, FDE 3, max 3
    pred[1, 0, :2, 1] += 2.5  # agent 1 mode 0: 2.5 m off on its valid steps → ADE 2.5, FDE 2.5, max 2.5
    pred[1, 0, 2:, 1] += 100.0  # (invalid steps, ignored)
    pred[1, 1, 1, 1] += 3.0  # agent 1 mode 1: 0 then 3 → ADE 1.5, FDE 3 (last valid step), max 3
    return pred, gt, valid


def test_min_ade_min_fde_and_miss_on_two_modes():
    pred, gt, valid = _two_mode_example()
    e = motion_errors(pred, gt, valid)
    np.testing.assert_allclose(e["min_ade"], [0.75, 1.5])
    np.testing.assert_allclose(e["min_fde"], [1.0, 2.5])
    np.testing.assert_array_equal(e["miss"], [False, True])  # min over modes of the max: 1 m, 2.5 m
    np.testing.assert_array_equal(e["counted"], [True, True])


def test_agent_without_valid_future_is_not_counted():
    pred, gt, valid = _two_mode_example()
    valid[1] = False
    e = motion_errors(pred, gt, valid)
    assert not e["counted"][1] and not e["miss"][1]


def test_greedy_match_prefers_confidence_then_distance():
    gt = np.array([[0.0, 0.0]])
    # the confident prediction takes the GT although the other one is closer
    match = greedy_match([[1.5, 0.0], [0.1, 0.0]], [0.9, 0.5], gt)
    np.testing.assert_array_equal(match, [0, -1])
    # threshold is strict: exactly 2 m does not match
    np.testing.assert_array_equal(greedy_match([[2.0, 0.0]], [1.0], gt), [-1])
    # invalid predictions and invalid GT never match
    np.testing.assert_array_equal(greedy_match([[0.0, 0.0]], [1.0], gt, pred_valid=[False]), [-1])
    np.testing.assert_array_equal(greedy_match([[0.0, 0.0]], [1.0], gt, gt_valid=[False]), [-1])


def test_epa_with_one_true_positive_and_one_false_positive():
    t = 12
    gt_future = np.zeros((1, 2, t, 5))
    gt_future[0, 0, :, 0] = 0.5 + np.arange(1, t + 1)  # GT 0 at (0.5, 0), driving +x
    gt_future[0, 1, :, 0] = 20.0  # GT 1 at (20, 0): nobody predicts it (a miss, not an FP)
    gt_valid = np.ones((1, 2, t), bool)
    pred_trajs = np.zeros((1, 3, 2, t, 2))
    pred_trajs[0, 0, 0] = gt_future[0, 0, :, :2] + [0.0, 1.0]  # best mode 1 m off → minFDE 1 < 2: TP
    sums = motion_sums(pred_xy=[[[0.0, 0.0], [10.0, 0.0], [0.0, 0.0]]], pred_score=[[0.9, 0.8, 0.7]],
                       pred_valid=[[True, True, False]], pred_trajs=pred_trajs,
                       gt_xy=[[[0.5, 0.0], [20.0, 0.0]]], gt_valid=[[True, True]], gt_future=gt_future,
                       gt_future_valid=gt_valid)
    assert (sums.traj_tp_count, sums.fp_count, sums.gt_count) == (1, 1, 2)
    m = sums.metrics()
    assert m["epa"] == pytest.approx((1 - 0.5 * 1) / 2)
    assert m["min_fde"] == pytest.approx(1.0)  # over the matched pair only
    assert m["miss_rate"] == 0.0


def test_matched_pair_with_large_fde_is_neither_trajectory_tp_nor_fp():
    gt_future = np.zeros((1, 1, 12, 5))
    pred_trajs = np.zeros((1, 1, 1, 12, 2)) + [0.0, 3.0]
    sums = motion_sums([[[0.0, 0.0]]], [[1.0]], [[True]], pred_trajs, [[[0.0, 0.0]]], [[True]], gt_future,
                       np.ones((1, 1, 12), bool))
    assert (sums.traj_tp_count, sums.fp_count, sums.gt_count) == (0, 0, 1)
    assert sums.metrics()["epa"] == 0.0


def _scene_from_two_mode_example():
    pred, gt, valid = _two_mode_example()
    future = np.zeros((1, 2, 12, 5))
    future[0, :, :4] = gt
    future_valid = np.zeros((1, 2, 12), bool)
    future_valid[0, :, :4] = valid
    motion_pred = np.zeros((1, 2, 2, 12, 2))
    motion_pred[0, :, :, :4] = pred
    agents = np.zeros((1, 2, 4, 8))  # both observed now: agent 0 at (0.5, 0), agent 1 at (0.5, 5)
    agents[0, :, -1, 0] = 0.5
    agents[0, 1, -1, 1] = 5.0
    agents_valid = np.ones((1, 2, 4), bool)
    return motion_pred, agents, agents_valid, future, future_valid


def test_motion_metrics_on_scene_tensors():
    m = motion_metrics(*_scene_from_two_mode_example())
    assert m["min_ade"] == pytest.approx((0.75 + 1.5) / 2)
    assert m["min_fde"] == pytest.approx((1.0 + 2.5) / 2)
    assert m["miss_rate"] == pytest.approx(0.5)
    assert m["epa"] == pytest.approx(1 / 2)  # both slots matched, no FP; only agent 0 has minFDE < 2 m


def test_motion_sums_merge_exactly_across_batches():
    scene = _scene_from_two_mode_example()
    one = scene_motion_sums(*scene)
    doubled = scene_motion_sums(*(np.concatenate([a, a]) for a in scene))
    assert one + one == doubled
    assert (one + one).metrics() == pytest.approx(one.metrics())


# ---------------------------------------------------------------- tables


def test_planning_table_prints_collision_in_percent_and_names_the_convention():
    row = {"l2_1s": 0.27, "l2_2s": 0.57, "l2_3s": 0.96, "l2_avg": 0.6, "collision_1s": 0.0,
           "collision_2s": 0.0004, "collision_3s": 0.0024, "collision_avg": float("nan")}
    text = format_planning_table({"FocalAD": row}, convention="stp3")
    header, _rule, line = text.splitlines()
    assert "L2 (m) [stp3] 1s" in header and "Col. (%) [stp3] avg" in header
    assert line.split(" | ")[1:] == ["0.27", "0.57", "0.96", "0.60", "0.00", "0.04", "0.24", "– |"]
    plain = format_planning_table({"FocalAD": row}, style="text")
    assert "FocalAD" in plain and "|" not in plain


def test_motion_table_uses_the_papers_decimals():
    text = format_motion_table({"FocalAD": {"min_ade": 0.612, "min_fde": 0.951, "miss_rate": 0.1344,
                                            "epa": 0.4901}})
    assert text.splitlines()[-1] == "| FocalAD | 0.61 | 0.95 | 0.134 | 0.490 |"
