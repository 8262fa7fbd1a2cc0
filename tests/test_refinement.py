"""The executed action (focalad_rl/model/refinement.py, executed_distribution.py): the refinement moves exactly the
waypoints it says, the distribution's log-prob, entropy and KL are the closed forms, samples stay in the box."""

from __future__ import annotations

import math

import pytest
import torch
from torch.distributions import Categorical, Normal, kl_divergence

from focalad_rl import envs
from focalad_rl.action import X_RANGE, Y_RANGE
from focalad_rl.config import ConfigError, load_config
from focalad_rl.envs.observation import MAP_AHEAD
from focalad_rl.envs.simple_plans import constant_velocity_plan
from focalad_rl.lane_relation import NUM_CUT_IN_FEATURES, NUM_GAP_FEATURES
from focalad_rl.model.executed_distribution import ExecutedPlanDistribution, executed_kl
from focalad_rl.model.head_spec import HeadSpec
from focalad_rl.model.refinement import (
    CUT_IN_KEY,
    EXECUTED_HORIZON,
    FEATURE_KEYS,
    GAP_KEY,
    LANE_CHANGE_TIME,
    LANE_KEY,
    LANE_WIDTH,
    LOG_STD_BOUNDS,
    MAP_REACH,
    NUM_REACH_FEATURES,
    REACH_KEY,
    PlanRefinement,
    check_dims,
    executed_waypoints,
    lane_availability,
    lane_reach,
    refine_plan,
    refinement_bounds,
    safe_lanes,
)

TIMES = torch.tensor([0.5, 1.0, 1.5, 2.0, 2.5, 3.0])


def straight_plan(speed: float = 10.0, y: float = 0.0) -> torch.Tensor:
    """[6, 2] constant speed along x (ego frame, m)."""
    return torch.stack([speed * TIMES, torch.full((6,), y)], dim=-1)


# ---------------------------------------------------------------- refine_plan / executed_waypoints


ACTING = TIMES.clamp(max=EXECUTED_HORIZON)  # the refinement acts for 1 s (waypoints 0 and 1), then holds


def test_acceleration_adds_half_a_t_squared_to_x_over_the_executed_second():
    plan = straight_plan(10.0)
    refined = refine_plan(plan, torch.tensor([2.0]), ("acceleration",))
    # x = 10 t + ½ · 2 · min(t, 1)²: 5.25, 11, then the plan's 10 m/s again: 16, 21, 26, 31 m; y unchanged
    assert refined[:, 0].tolist() == pytest.approx([5.25, 11.0, 16.0, 21.0, 26.0, 31.0])
    assert torch.equal(refined[:, 1], plan[:, 1])
    # a gentle brake: 10 t − ¼ min(t, 1)²
    braked = refine_plan(plan, torch.tensor([-0.5]), ("acceleration",))
    assert braked[:, 0].tolist() == pytest.approx((10 * TIMES - 0.25 * ACTING**2).tolist())
    # the two waypoints the tracker reads are ½ a t² exactly, as with a refinement held for all 3 s
    assert refined[:2, 0].tolist() == pytest.approx((10 * TIMES[:2] + TIMES[:2] ** 2).tolist())


def test_lateral_offset_adds_d_t_over_three_to_y():
    plan = straight_plan(10.0, y=0.5)
    refined = refine_plan(plan, torch.tensor([0.0, 0.9]), ("acceleration", "lateral_offset"))
    assert refined[:, 1].tolist() == pytest.approx((0.5 + 0.9 * ACTING / 3.0).tolist())  # 0.65, then 0.8 m
    assert refined[:, 0].tolist() == pytest.approx(plan[:, 0].tolist())
    # the dims order is the refinement's order: lateral first, then acceleration
    both = refine_plan(plan, torch.tensor([-0.3, 1.0]), ("lateral_offset", "acceleration"))
    assert both[-1].tolist() == pytest.approx([30.0 + 0.5 * 1.0, 0.5 - 0.3 / 3.0])


def test_braking_past_standstill_never_reverses():
    plan = straight_plan(5.0)
    refined = refine_plan(plan, torch.tensor([-12.0]), ("acceleration",))
    x = refined[:, 0]
    # unclamped: 5 t − 6 min(t, 1)² is 1.0, −1.0, 1.5, 4, … m: the car stops at 1.0 m, then takes up the plan's
    # own speed again once the offset is held
    assert x.tolist() == pytest.approx([1.0, 1.0, 1.5, 4.0, 6.5, 9.0])
    assert (x >= 0).all() and (x[1:] >= x[:-1]).all()
    # batched: every row non-decreasing and never behind the ego, whatever the brake
    g = torch.Generator().manual_seed(0)
    plans = torch.rand(64, 6, 2, generator=g) * 20
    accel = -12.0 * torch.rand(64, 1, generator=g)
    xs = refine_plan(plans.sort(dim=-2).values, accel, ("acceleration",))[..., 0]
    assert (xs >= 0).all() and (xs[:, 1:] >= xs[:, :-1]).all()


def test_executed_waypoints_picks_the_mode_and_clamps_into_the_box():
    plan_traj = torch.stack([straight_plan(10.0), straight_plan(20.0, y=3.0), straight_plan(60.0, y=-30.0)])
    plan_traj = plan_traj.unsqueeze(0).repeat(2, 1, 1, 1)  # [2, 3 modes, 6, 2]
    mode = torch.tensor([1, 2])
    refinement = torch.tensor([[0.0], [3.0]])
    out = executed_waypoints(plan_traj, mode, refinement, ("acceleration",))
    assert out.shape == (2, 12)
    torch.testing.assert_close(out[0], plan_traj[0, 1].flatten())  # mode 1, no refinement: the plan itself
    wp = out[1].reshape(6, 2)
    expected_x = (60 * TIMES + 1.5 * ACTING**2).clamp(max=X_RANGE[1])  # 180 m + 1.5 m at 3 s → 130 m
    torch.testing.assert_close(wp[:, 0], expected_x)
    assert wp[-1, 0] == X_RANGE[1] and (wp[:, 1] == Y_RANGE[0]).all()  # y = −30 m clamped to −20 m


def test_check_dims_and_bounds():
    assert check_dims(["lateral_offset"]) == ("lateral_offset",)
    with pytest.raises(ValueError, match="'jerk' is not one of"):
        check_dims(["jerk"])
    with pytest.raises(ValueError, match="distinct"):
        check_dims(["acceleration", "acceleration"])
    low, high = refinement_bounds(("acceleration", "lateral_offset"))
    assert low.tolist() == [-12.0, -4.0] and high.tolist() == [3.0, 4.0]


# ---------------------------------------------------------------- ExecutedPlanDistribution


def random_distribution(seed: int, batch: int = 4, modes: int = 3, dims: int = 2, wide: bool = False):
    g = torch.Generator().manual_seed(seed)
    logits = torch.randn(batch, modes, generator=g)
    mean = torch.randn(batch, dims, generator=g) * 0.5
    log_std = torch.randn(dims, generator=g) * 0.3 - 0.5
    bound = 1e6 if wide else 1.0
    return ExecutedPlanDistribution(logits, mean, log_std, torch.full((dims,), -bound), torch.full((dims,), bound))


def test_log_prob_is_categorical_plus_gaussian_by_hand():
    dist = random_distribution(0)
    choice = torch.tensor([[0.0, 0.1, -0.2], [2.0, 0.5, 0.5], [1.0, -0.9, 0.0], [2.0, 0.0, 1.0]])
    for b in range(4):
        k = int(choice[b, 0])
        log_pk = dist.logits[b, k] - torch.logsumexp(dist.logits[b], -1)
        sigma = dist.log_std[b].exp()
        gauss = sum(-0.5 * ((choice[b, 1 + j] - dist.mean[b, j]) / sigma[j]) ** 2 - torch.log(sigma[j])
                    - 0.5 * math.log(2 * math.pi) for j in range(2))
        assert float(dist.log_prob(choice)[b]) == pytest.approx(float(log_pk + gauss), abs=1e-5)
    with pytest.raises(ValueError, match="plan mode outside 0 … 2"):
        dist.log_prob(torch.tensor([[3.0, 0.0, 0.0]] * 4))


def test_one_mode_is_the_refinement_alone():
    dist = ExecutedPlanDistribution(torch.zeros(2, 1), torch.tensor([[1.0], [-1.0]]), torch.tensor([0.0]),
                                    torch.tensor([-12.0]), torch.tensor([3.0]))
    choice = torch.tensor([[0.0, 1.0], [0.0, 0.0]])
    expected = Normal(torch.tensor([1.0, -1.0]), 1.0).log_prob(torch.tensor([1.0, 0.0]))
    torch.testing.assert_close(dist.log_prob(choice), expected)


def test_sample_stays_inside_the_box_and_deterministic_is_argmax_and_mean():
    logits = torch.tensor([[0.0, 3.0, 0.0]]).repeat(2000, 1)
    mean = torch.tensor([[2.5, 0.0]]).repeat(2000, 1)
    dist = ExecutedPlanDistribution(logits, mean, torch.tensor([1.5, 1.0]), torch.tensor([-12.0, -1.0]),
                                    torch.tensor([3.0, 1.0]))
    choice = dist.sample(torch.Generator().manual_seed(0))
    assert choice.shape == (2000, 3)
    assert set(choice[:, 0].tolist()) == {0.0, 1.0, 2.0}
    assert (choice[:, 1] <= 3.0).all() and (choice[:, 1] >= -12.0).all()
    assert (choice[:, 2].abs() <= 1.0).all()
    assert (choice[:, 1] == 3.0).float().mean() > 0.3  # σ 1.5 above 2.5: ~37 % of draws clamped to the top
    assert 0.8 < (choice[:, 0] == 1).float().mean() < 0.95  # p(1) = e³ / (e³ + 2) = 0.91
    again = dist.sample(torch.Generator().manual_seed(0))
    assert torch.equal(choice, again)
    assert dist.deterministic[0].tolist() == [1.0, 2.5, 0.0]
    far = ExecutedPlanDistribution(logits[:1], torch.tensor([[9.0, -4.0]]), torch.zeros(2),
                                   torch.tensor([-12.0, -1.0]), torch.tensor([3.0, 1.0]))
    assert far.deterministic[0].tolist() == [1.0, 3.0, -1.0]


def test_entropy_is_categorical_plus_gaussian():
    dist = random_distribution(1)
    expected = Categorical(logits=dist.logits).entropy() + Normal(dist.mean, dist.log_std.exp()).entropy().sum(-1)
    torch.testing.assert_close(dist.entropy(), expected)


def test_kl_mean_std_scores_the_mean_shift_at_a_fixed_sigma():
    p, q = random_distribution(2, wide=True), random_distribution(3, wide=True)
    shift = (p.mean - q.mean).square().sum(-1)
    own = (p.mean - q.mean).square() / (2 * (2 * q.log_std).exp())
    torch.testing.assert_close(executed_kl(p, q, mean_std=0.3) - executed_kl(p, q),
                               shift / (2 * 0.09) - own.sum(-1))
    same_sigma = ExecutedPlanDistribution(p.logits, q.mean, p.log_std[0], p.low, p.high)
    torch.testing.assert_close(executed_kl(p, same_sigma, mean_std=0.3), shift / 0.18)  # only the means differ


def test_kl_zero_for_identical_and_matches_torch_and_monte_carlo():
    p, same = random_distribution(2, wide=True), random_distribution(2, wide=True)
    assert executed_kl(p, same).abs().max() < 1e-6
    q = random_distribution(3, wide=True)
    kl = executed_kl(p, q)
    expected = (kl_divergence(Categorical(logits=p.logits), Categorical(logits=q.logits))
                + kl_divergence(Normal(p.mean, p.log_std.exp()), Normal(q.mean, q.log_std.exp())).sum(-1))
    torch.testing.assert_close(kl, expected)
    assert (kl > 0.01).all()
    # Monte Carlo over the joint samples (wide box: no clamping, so log_prob is the exact density)
    n = 40_000
    g = torch.Generator().manual_seed(4)

    def rep(d):
        return ExecutedPlanDistribution(d.logits.repeat(n, 1), d.mean.repeat(n, 1), d.log_std[0], d.low, d.high)

    big_p, big_q = rep(p), rep(q)
    samples = big_p.sample(g)
    ratio = (big_p.log_prob(samples) - big_q.log_prob(samples)).reshape(n, 4)
    stderr = ratio.std(0) / math.sqrt(n)
    assert ((ratio.mean(0) - kl).abs() < 4 * stderr + 1e-3).all(), (ratio.mean(0), kl)


def test_shape_mismatch_is_refused():
    with pytest.raises(ValueError, match="do not share batch and refinement dimensions"):
        ExecutedPlanDistribution(torch.zeros(3, 2), torch.zeros(4, 1), torch.zeros(1), torch.zeros(1),
                                 torch.ones(1))


# ---------------------------------------------------------------- PlanRefinement


def head_inputs(batch: int = 5, modes: int = 3, dim: int = 8, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    plan = torch.rand(batch, modes, 6, 2, generator=g) * 10
    plan[..., 0] = plan[..., 0].sort(-1).values
    out = {"plan_traj": plan, "plan_logits": torch.randn(batch, modes, generator=g)}
    out.update({k: torch.randn(batch, dim, generator=g) for k in FEATURE_KEYS})
    return out


def test_fresh_head_is_the_pretrained_plan_exactly():
    torch.manual_seed(0)
    head = PlanRefinement(8, 3, HeadSpec(refinement=["acceleration", "lateral_offset"], hidden_dim=16,
                                         acceleration_std=1.0, lateral_std=0.2))
    out = head_inputs()
    dist = head.distribution(out)
    assert torch.equal(dist.mean, torch.zeros(5, 2)) and torch.equal(dist.logits, out["plan_logits"])
    torch.testing.assert_close(dist.log_std[0].exp(), torch.tensor([1.0, 0.2]))
    waypoints = head.waypoints(out["plan_traj"], dist.deterministic)
    best = out["plan_logits"].argmax(-1)
    assert torch.equal(waypoints, out["plan_traj"][torch.arange(5), best].flatten(-2))
    assert head.spec.dims == ("acceleration", "lateral_offset") and head.spec.scene_only()
    with pytest.raises(ConfigError, match="acceleration_std"):
        load_config(HeadSpec, overrides=["acceleration_std=0"])


def test_log_std_is_clamped_and_the_head_reads_its_inputs():
    torch.manual_seed(0)
    head = PlanRefinement(8, 3, HeadSpec(hidden_dim=16))
    with torch.no_grad():
        head.log_std.fill_(10.0)
    out = head_inputs()
    assert float(head.distribution(out).log_std.detach().max()) == LOG_STD_BOUNDS[1]
    torch.nn.init.normal_(head.net[-1].weight)  # a trained head: the mean depends on features and plan
    base = head.distribution(out).mean
    for key in (*FEATURE_KEYS, "plan_traj"):
        moved = dict(out, **{key: out[key] + 1.0})
        assert (head.distribution(moved).mean - base).abs().max() > 1e-4, key


def test_a_gap_reading_head_starts_at_the_pretrained_plan_and_reads_the_gaps():
    torch.manual_seed(0)
    head = PlanRefinement(8, 3, HeadSpec(hidden_dim=16, gap_features=True))
    out = head_inputs()
    with pytest.raises(ValueError, match="needs 'lane_gaps'"):
        head.distribution(out)
    out[GAP_KEY] = torch.rand(5, NUM_GAP_FEATURES)
    dist = head.distribution(out)
    assert torch.equal(dist.mean, torch.zeros(5, 1)) and torch.equal(dist.logits, out["plan_logits"])
    assert head.spec.gap_features and not head.spec.scene_only() and head.scene_keys() == (GAP_KEY,)
    torch.nn.init.normal_(head.net[-1].weight)
    moved = dict(out, **{GAP_KEY: out[GAP_KEY] + 1.0})
    assert (head.distribution(moved).mean - head.distribution(out).mean).abs().max() > 1e-4


@pytest.mark.parametrize(("flag", "key", "size", "other"), [
    ("cut_in_features", CUT_IN_KEY, NUM_CUT_IN_FEATURES, "reach_features"),
    ("reach_features", REACH_KEY, NUM_REACH_FEATURES, "cut_in_features"),
])
def test_a_reading_head_starts_at_the_pretrained_plan_and_reads_its_reading(flag, key, size, other):
    torch.manual_seed(0)
    head = PlanRefinement(8, 3, HeadSpec(hidden_dim=16, gap_features=True, **{flag: True}))
    out = head_inputs()
    out[GAP_KEY] = torch.rand(5, NUM_GAP_FEATURES)
    with pytest.raises(ValueError, match=f"needs '{key}'"):
        head.distribution(out)
    out[key] = torch.rand(5, size)
    dist = head.distribution(out)
    assert torch.equal(dist.mean, torch.zeros(5, 1)) and torch.equal(dist.logits, out["plan_logits"])
    assert getattr(head.spec, flag) and not getattr(head.spec, other) and head.scene_keys() == (GAP_KEY, key)
    torch.nn.init.normal_(head.net[-1].weight)
    moved = dict(out, **{key: out[key] + 1.0})
    assert (head.distribution(moved).mean - head.distribution(out).mean).abs().max() > 1e-4
    with pytest.raises(TypeError, match="unknown inputs"):
        head(out["plan_traj"], out["plan_logits"], *(out[k] for k in FEATURE_KEYS), lane_ramp=out[key])


# ---------------------------------------------------------------- lane changes


def lane_map(centres: list[float], heading: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
    """[M, P, 4] straight lane centre lines at lateral ``centres`` (ego frame, m) from x = −30 to 90 m, and valid."""
    x = torch.linspace(-30.0, 90.0, 20)
    lanes = [torch.stack([x, c + x * math.tan(heading), torch.full_like(x, math.cos(heading)),
                          torch.full_like(x, math.sin(heading))], dim=-1) for c in centres]
    lanes += [torch.zeros(20, 4)] * (6 - len(centres))  # padding rows, invalid
    valid = torch.zeros(6, 20, dtype=torch.bool)
    valid[:len(centres)] = True
    return torch.stack(lanes), valid


def status(lane_offset: float = 0.0, lane_heading: float = 0.0) -> torch.Tensor:
    return torch.tensor([20.0, 0.0, 0.0, lane_offset, lane_heading, 30.0])


def test_lane_availability_reads_the_lanes_beside_the_ego_from_the_map():
    middle, valid = lane_map([4.0, 0.0, -4.0])  # a three-lane road, ego in the middle lane
    assert lane_availability(middle, valid, status()).tolist() == [True, True, True]
    leftmost, valid = lane_map([0.0, -4.0, -8.0])
    assert lane_availability(leftmost, valid, status()).tolist() == [True, False, True]
    rightmost, valid = lane_map([8.0, 4.0, 0.0])
    assert lane_availability(rightmost, valid, status()).tolist() == [True, True, False]
    # 1.5 m left of its lane centre in the leftmost lane: the lane to its right is at −5.5 m, still found
    shifted, valid = lane_map([-1.5, -5.5])
    assert lane_availability(shifted, valid, status(1.5)).tolist() == [True, False, True]
    # a slanted road (lane heading 0.1 rad): the centre lines are extrapolated to x = 0, not read at x = −30 m
    slanted, valid = lane_map([4.0, 0.0], heading=0.1)
    assert lane_availability(slanted, valid, status()).tolist() == [True, True, False]
    # batched, and a one-lane road offers nothing but keep
    single, valid = lane_map([0.0])
    both = lane_availability(torch.stack([middle, single]), torch.stack([lane_map([4.0, 0.0, -4.0])[1], valid]),
                             torch.stack([status(), status()]))
    assert both.tolist() == [[True, True, True], [True, False, False]]


def test_lane_reach_says_which_lanes_exist_beside_the_ego_and_where_each_ends():
    assert MAP_REACH == MAP_AHEAD  # a lane that runs past the map reads exactly 1
    road, valid = lane_map([0.0, -4.0])  # ego in the leftmost lane, one lane to its right
    assert lane_reach(road, valid, status()).tolist() == [0.0, 1.0, 1.0, 0.0, 1.0]
    ramp = valid.clone()
    ramp[1, road[1, :, 0] > 40.0] = False  # the lane to the right (an on-ramp) ends 40 m ahead
    last_x = road[1, ramp[1], 0].max().item()
    assert lane_reach(road, ramp, status()).tolist() == pytest.approx([0.0, 1.0, 1.0, 0.0, last_x / MAP_REACH])
    # the ramp exists, but it is no lane to change into; a lane that ends with the ego's own (the road's end) is
    assert lane_availability(road, ramp, status()).tolist() == [True, False, False]
    road_end = valid.clone()
    road_end[:2, road[0, :, 0] > 40.0] = False
    assert lane_availability(road, road_end, status()).tolist() == [True, False, True]
    # batched with a three-lane road
    middle, middle_valid = lane_map([4.0, 0.0, -4.0])
    reach = lane_reach(torch.stack([road, middle]), torch.stack([ramp, middle_valid]), torch.stack([status(), status()]))
    assert reach[1].tolist() == [1.0, 1.0, 1.0, 1.0, 1.0] and reach[0, 1] == 1.0


def test_a_merge_shows_its_ramp_ending_before_the_merging_car_leaves_it():
    env = envs.make("focalad/merge-v0", config={"difficulty": 1.0})
    obs, _ = env.reset(seed=1000)
    merging = next(v for v in env.unwrapped.road.vehicles if getattr(v, "role", None) == "adversary")
    readings = []  # (right lane exists, its reach, offered for a change) per decision while the car waits
    while merging.phase == "wait":
        reach = lane_reach(*(torch.as_tensor(obs[k]) for k in ("map", "map_valid", "ego_status")))
        available = lane_availability(*(torch.as_tensor(obs[k]) for k in ("map", "map_valid", "ego_status")))
        readings.append((bool(reach[1]), float(reach[4]), bool(available[2])))
        obs, _, terminated, truncated, _ = env.step(constant_velocity_plan(obs))
        assert not (terminated or truncated)
    assert all(exists for exists, _, _ in readings)  # the ramp is the lane right of the ego all along
    assert readings[0][1] == 1.0 and readings[-1][1] < 0.8  # it ends within the map before the merge begins
    assert readings[0][2] and not readings[-1][2]  # offered for a lane change until its end is in sight
    env.close()


def gaps(left_rear: tuple[float, float] | None = None, right_front: tuple[float, float] | None = None) -> torch.Tensor:
    """[12] lane_gaps with every side empty but the given (bumper gap m, closing speed m/s) cars."""
    features = torch.tensor([3.0, 0.0] * 6)  # MAX_GAP, no closing: an empty stretch of lane
    for index, car in ((6, left_rear), (8, right_front)):  # GAP_NAMES: own, left, right × front, rear
        if car is not None:
            features[index:index + 2] = torch.tensor([car[0] / 30.0, car[1] / 10.0])
    return features


def test_safe_lanes_refuses_a_change_in_front_of_a_close_or_fast_follower():
    assert safe_lanes(gaps()).tolist() == [True, True, True]
    assert safe_lanes(gaps(left_rear=(2.0, 0.0))).tolist() == [True, False, True]  # a car in the blind spot
    assert safe_lanes(gaps(left_rear=(30.0, 10.0))).tolist() == [True, True, True]  # 30 m ≥ 5 m + 2 s × 10 m/s
    assert safe_lanes(gaps(left_rear=(30.0, 15.0))).tolist() == [True, False, True]  # it would close 30 m in 2 s
    assert safe_lanes(gaps(left_rear=(6.0, -5.0))).tolist() == [True, True, True]  # falling back: the gap opens
    assert safe_lanes(gaps(right_front=(12.0, 8.0))).tolist() == [True, True, False]  # 12 m < 5 m + 1 s × 8 m/s
    both = safe_lanes(torch.stack([gaps(left_rear=(2.0, 0.0)), gaps(right_front=(3.0, 0.0))]))
    assert both.tolist() == [[True, False, True], [True, True, False]]


def test_a_lane_safe_head_never_changes_into_an_unsafe_lane_and_reads_the_gaps_only_for_the_mask():
    torch.manual_seed(0)
    with pytest.raises(ConfigError, match="needs lane_change=true"):
        PlanRefinement(8, 2, HeadSpec(hidden_dim=16, lane_safety=True))
    head = PlanRefinement(8, 2, HeadSpec(hidden_dim=16, lane_change=True, lane_safety=True))
    assert head.scene_keys() == (LANE_KEY, GAP_KEY) and head.spec.lane_safety
    plain = PlanRefinement(8, 2, HeadSpec(hidden_dim=16, lane_change=True))
    assert plain.net[0].in_features == head.net[0].in_features  # the gaps are no input: the same weights fit
    torch.nn.init.normal_(head.net[-1].weight, std=3.0)
    out = lane_head_inputs([[True, True, True]] * 2)
    out[GAP_KEY] = torch.stack([gaps(left_rear=(2.0, 0.0)), gaps()])
    probs = head.distribution(out).logits.softmax(-1).view(2, 2, 3).sum(-2)  # [batch, lane]
    assert probs[0, 1] == 0.0 and probs[0, 2] > 0.0 and (probs[1] > 0.0).all()
    with pytest.raises(ValueError, match="needs 'lane_gaps'"):
        head.distribution(lane_head_inputs([[True, True, True]]))


def test_a_lane_change_shifts_the_plan_one_lane_over_a_smoothstep():
    plan = straight_plan(10.0, y=0.2)
    u = (TIMES / LANE_CHANGE_TIME).clamp(max=1.0)
    shift = LANE_WIDTH * (3 * u**2 - 2 * u**3)
    left = refine_plan(plan, torch.tensor([0.0]), ("acceleration",), lane=torch.tensor(1))
    right = refine_plan(plan, torch.tensor([0.0]), ("acceleration",), lane=torch.tensor(2))
    keep = refine_plan(plan, torch.tensor([0.0]), ("acceleration",), lane=torch.tensor(0))
    assert left[:, 1].tolist() == pytest.approx((0.2 + shift).tolist())  # y is left: + one lane by 1.5 s
    assert right[:, 1].tolist() == pytest.approx((0.2 - shift).tolist())
    assert left[-1, 1] == pytest.approx(4.2) and torch.equal(keep, plan)
    assert torch.equal(left[:, 0], plan[:, 0])  # sideways only


def lane_head_inputs(available: list[list[bool]], modes: int = 2):
    out = head_inputs(batch=len(available), modes=modes)
    out[LANE_KEY] = torch.tensor(available)
    return out


def test_lane_changing_head_starts_at_keep_and_never_picks_a_missing_lane():
    torch.manual_seed(0)
    head = PlanRefinement(8, 2, HeadSpec(hidden_dim=16, lane_change=True, lane_change_logit=-3.0))
    out = lane_head_inputs([[True, True, True], [True, False, True], [True, False, False]])
    dist = head.distribution(out)
    assert dist.logits.shape == (3, 6)  # (mode, lane) pairs, mode-major
    probs = dist.log_mode_probs.exp().reshape(3, 2, 3)
    # the lane split is the same for every mode; a change starts at e^-3 of keep's probability
    lane_probs = probs.sum(1)
    change = math.exp(-3) / (1 + 2 * math.exp(-3))
    assert lane_probs[0].tolist() == pytest.approx([1 - 2 * change, change, change])
    assert lane_probs[1, 1] == 0 and lane_probs[2, 1:].tolist() == [0.0, 0.0]
    torch.testing.assert_close(probs.sum(2), out["plan_logits"].softmax(-1))  # the mode split is the backbone's
    # the deterministic choice keeps the lane and executes the pretrained plan exactly
    choice = dist.deterministic
    mode, lane, _ = head.split_choice(choice)
    assert lane.tolist() == [0, 0, 0] and torch.equal(mode, out["plan_logits"].argmax(-1))
    torch.testing.assert_close(head.waypoints(out["plan_traj"], choice),
                               out["plan_traj"][torch.arange(3), mode].flatten(-2))
    # samples, entropy and KL stay finite and never land on a missing lane
    samples = torch.stack([dist.sample(torch.Generator().manual_seed(s)) for s in range(200)])
    lanes = samples[..., 0].round().long() % 3
    assert not (lanes[:, 1] == 1).any() and (lanes[:, 2] == 0).all() and (lanes[:, 0] != 0).any()
    assert torch.isfinite(dist.entropy()).all() and torch.isfinite(dist.log_prob(samples[0])).all()
    with torch.no_grad():
        assert float(executed_kl(dist, head.distribution(out)).abs().max()) < 1e-6
    assert head.spec.architecture() == {"refinement": ["acceleration"], "hidden_dim": 16, "lane_change": True,
                                        "lane_change_logit": -3.0, "gap_features": False,
                                        "cut_in_features": False, "reach_features": False, "agent_tokens": False,
                                        "agent_motion": False, "learned_gaps": False, "lane_query": False, "lane_safety": False,
                                        "action": "refinement"}
    with pytest.raises(ValueError, match="needs 'lane_available'"):
        head.distribution(head_inputs(batch=3, modes=2))


def test_gumbel_sampling_draws_the_categorical():
    dist = random_distribution(3, batch=1, modes=4)
    g = torch.Generator().manual_seed(0)
    draws = 20000
    uniform = torch.rand(draws, 4, generator=g).clamp(1e-10, 1 - 1e-7)
    gumbel = -torch.log(-torch.log(uniform))
    modes = (dist.logits + gumbel).argmax(-1)
    frequency = torch.bincount(modes, minlength=4).float() / draws
    torch.testing.assert_close(frequency, dist.log_mode_probs.exp()[0], atol=0.015, rtol=0)
    choice = dist.sample(noise=torch.zeros(1, 2), gumbel=gumbel[:1])
    assert int(choice[0, 0]) == int(modes[0]) and torch.equal(choice[0, 1:], dist.mean[0].clamp(-1, 1))
