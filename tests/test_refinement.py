"""The executed action (focalad_rl/model/refinement.py, executed_distribution.py): the refinement moves exactly the
waypoints it says, the distribution's log-prob, entropy and KL are the closed forms, samples stay in the box."""

from __future__ import annotations

import math

import pytest
import torch
from torch.distributions import Categorical, Normal, kl_divergence

from focalad_rl.action import X_RANGE, Y_RANGE
from focalad_rl.model.executed_distribution import ExecutedPlanDistribution, executed_kl
from focalad_rl.model.refinement import (
    FEATURE_KEYS,
    LOG_STD_BOUNDS,
    PlanRefinement,
    check_dims,
    executed_waypoints,
    refine_plan,
    refinement_bounds,
)

TIMES = torch.tensor([0.5, 1.0, 1.5, 2.0, 2.5, 3.0])


def straight_plan(speed: float = 10.0, y: float = 0.0) -> torch.Tensor:
    """[6, 2] constant speed along x (ego frame, m)."""
    return torch.stack([speed * TIMES, torch.full((6,), y)], dim=-1)


# ---------------------------------------------------------------- refine_plan / executed_waypoints


def test_acceleration_adds_half_a_t_squared_to_x():
    plan = straight_plan(10.0)
    refined = refine_plan(plan, torch.tensor([2.0]), ("acceleration",))
    # x = 10 t + ½ · 2 · t²: 5.25, 11, 17.25, 24, 31.25, 39 m; y unchanged
    assert refined[:, 0].tolist() == pytest.approx([5.25, 11.0, 17.25, 24.0, 31.25, 39.0])
    assert torch.equal(refined[:, 1], plan[:, 1])
    # a gentle brake: 10 t − ¼ t² (still moving forward after 3 s)
    braked = refine_plan(plan, torch.tensor([-0.5]), ("acceleration",))
    assert braked[:, 0].tolist() == pytest.approx((10 * TIMES - 0.25 * TIMES**2).tolist())


def test_lateral_offset_adds_d_t_over_three_to_y():
    plan = straight_plan(10.0, y=0.5)
    refined = refine_plan(plan, torch.tensor([0.0, 0.9]), ("acceleration", "lateral_offset"))
    assert refined[:, 1].tolist() == pytest.approx((0.5 + 0.9 * TIMES / 3.0).tolist())  # 0.65 … 1.4 m
    assert refined[:, 0].tolist() == pytest.approx(plan[:, 0].tolist())
    # the dims order is the refinement's order: lateral first, then acceleration
    both = refine_plan(plan, torch.tensor([-0.3, 1.0]), ("lateral_offset", "acceleration"))
    assert both[-1].tolist() == pytest.approx([30.0 + 0.5 * 9.0, 0.5 - 0.3])


def test_braking_past_standstill_never_reverses():
    plan = straight_plan(5.0)
    refined = refine_plan(plan, torch.tensor([-12.0]), ("acceleration",))
    x = refined[:, 0]
    # unclamped: 5 t − 6 t² is 1.0, −1.0, … m; the car stops at 1.0 m and stays there
    assert x.tolist() == pytest.approx([1.0] * 6)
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
    expected_x = (60 * TIMES + 1.5 * TIMES**2).clamp(max=X_RANGE[1])  # 180 m + 13.5 m at 3 s → 130 m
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
    head = PlanRefinement(8, 3, ("acceleration", "lateral_offset"), hidden_dim=16, init_std=[1.0, 0.2])
    out = head_inputs()
    dist = head.distribution(out)
    assert torch.equal(dist.mean, torch.zeros(5, 2)) and torch.equal(dist.logits, out["plan_logits"])
    torch.testing.assert_close(dist.log_std[0].exp(), torch.tensor([1.0, 0.2]))
    waypoints = head.waypoints(out["plan_traj"], dist.deterministic)
    best = out["plan_logits"].argmax(-1)
    assert torch.equal(waypoints, out["plan_traj"][torch.arange(5), best].flatten(-2))
    assert head.spec() == {"dims": ["acceleration", "lateral_offset"], "plan_modes": 3, "hidden_dim": 16}
    with pytest.raises(ValueError, match="one positive σ per dimension"):
        PlanRefinement(8, 3, ("acceleration",), init_std=[1.0, 2.0])


def test_log_std_is_clamped_and_the_head_reads_its_inputs():
    torch.manual_seed(0)
    head = PlanRefinement(8, 3, ("acceleration",), hidden_dim=16)
    with torch.no_grad():
        head.log_std.fill_(10.0)
    out = head_inputs()
    assert float(head.distribution(out).log_std.detach().max()) == LOG_STD_BOUNDS[1]
    torch.nn.init.normal_(head.net[-1].weight)  # a trained head: the mean depends on features and plan
    base = head.distribution(out).mean
    for key in (*FEATURE_KEYS, "plan_traj"):
        moved = dict(out, **{key: out[key] + 1.0})
        assert (head.distribution(moved).mean - base).abs().max() > 1e-4, key
