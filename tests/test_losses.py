"""Imitation losses: WTA by hand, FLA weights and their detach switch, score supervision, top-k recall, training."""

import math

import pytest
import torch
import torch.nn.functional as F
from test_model import make_scene  # tests/ is on sys.path under pytest's default import mode

from focalad_rl.losses import (
    LOSS_KEYS,
    LossConfig,
    fla_loss,
    fla_weights,
    imitation_loss,
    topk_hits,
    topk_recall,
    wta_loss,
)
from focalad_rl.model import ModelConfig, make_model
from focalad_rl.scene import NUM_AGENTS


def test_wta_picks_best_mode_over_valid_steps_by_hand():
    target = torch.tensor([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    valid = torch.tensor([True, True, False])
    traj = torch.stack([
        torch.tensor([[0.0, 3.0], [1.0, 3.0], [2.0, 0.0]]),  # ADE over valid steps 3.0 (perfect at the invalid one)
        torch.tensor([[0.5, 0.0], [1.0, 0.5], [9.0, 9.0]]),  # ADE 0.5 → the winner
    ])
    logits = torch.tensor([0.3, -0.2])
    out = wta_loss(traj, logits, target, valid, smooth_l1_beta=1.0)
    assert out.best_mode.item() == 1 and out.has_target.item()
    assert out.min_ade.item() == pytest.approx(0.5)
    # smooth-L1 (beta 1) of 0.5 is 0.5·0.5² = 0.125, one such error per valid step, mean over 2 steps
    assert out.reg.item() == pytest.approx(0.125)
    assert out.cls.item() == pytest.approx(-math.log(math.exp(-0.2) / (math.exp(0.3) + math.exp(-0.2))))
    l2 = wta_loss(traj, logits, target, valid, regression="l2")
    assert l2.reg.item() == pytest.approx(0.25)


def test_wta_without_valid_steps_is_zero_with_zero_gradient():
    traj = torch.randn(2, 3, 4, 2, requires_grad=True)
    logits = torch.randn(2, 3, requires_grad=True)
    target = torch.full((2, 4, 2), 1e6)  # garbage under an all-false mask
    valid = torch.zeros(2, 4, dtype=torch.bool)
    out = wta_loss(traj, logits, target, valid)
    assert torch.all(out.reg == 0) and torch.all(out.cls == 0) and not out.has_target.any()
    (out.reg.sum() + out.cls.sum()).backward()
    assert torch.all(traj.grad == 0) and torch.all(logits.grad == 0)


def test_fla_weights_are_softmax_of_topk_scores_and_match_alpha():
    torch.manual_seed(0)
    model = make_model(ModelConfig(top_k=4)).eval()
    scene = make_scene(present=(0, 2, 4, 6, 8, 10))
    out = model(scene)
    eligible = out["topk_valid"].clone()
    w = fla_weights(out["scores"], out["topk_index"], eligible)
    assert torch.allclose(w, torch.softmax(out["scores"].gather(1, out["topk_index"]), -1), atol=1e-6)
    assert torch.allclose(w, out["alpha"], atol=1e-6)  # every pick has a future, so w == α
    eligible[:, 0] = False  # a pick without a future gets no weight; the rest renormalise
    w = fla_weights(out["scores"], out["topk_index"], eligible)
    assert torch.all(w[:, 0] == 0)
    assert torch.allclose(w[:, 1:], torch.softmax(out["scores"].gather(1, out["topk_index"][:, 1:]), -1), atol=1e-6)


def _fla_case():
    scores = torch.tensor([[0.0, 1.0, 2.0, -1e4]], requires_grad=True)
    agent_loss = torch.tensor([[4.0, 1.0, 0.5, 0.0]])
    has_target = torch.tensor([[True, True, True, False]])
    index = torch.tensor([[2, 1, 0]])
    valid = torch.tensor([[True, True, True]])
    return scores, agent_loss, has_target, index, valid


def test_fla_value_and_detach_switch_controls_score_gradients():
    scores, agent_loss, has_target, index, valid = _fla_case()
    loss, w = fla_loss(agent_loss, has_target, scores, index, valid, detach=True)
    expected_w = torch.softmax(torch.tensor([2.0, 1.0, 0.0]), 0)
    assert torch.allclose(w[0], expected_w)
    assert loss.item() == pytest.approx(float((expected_w * torch.tensor([0.5, 1.0, 4.0])).sum()))
    assert not loss.requires_grad  # nothing else to differentiate here: the scores got no gradient

    scores, agent_loss, has_target, index, valid = _fla_case()
    loss, _ = fla_loss(agent_loss, has_target, scores, index, valid, detach=False)
    loss.backward()
    grad = scores.grad[0]
    # undetached, descent raises the score of the easiest agent (slot 2) and lowers the hardest (slot 0)
    assert grad[2] < 0 and grad[0] > 0 and grad[3] == 0
    assert grad.sum().abs() < 1e-6  # softmax: the weights only move between agents


def test_fla_with_no_eligible_agent_is_zero():
    scores, agent_loss, _, index, valid = _fla_case()
    loss, w = fla_loss(agent_loss, torch.zeros(1, 4, dtype=torch.bool), scores, index, valid, detach=False)
    assert loss.item() == 0 and torch.all(w == 0)


def test_imitation_loss_keys_total_and_empty_batch():
    torch.manual_seed(0)
    model = make_model()
    scene = make_scene()
    cfg = LossConfig(motion=1.0, motion_cls=0.3, fla=2.0, plan=1.5, plan_cls=0.2)
    losses = imitation_loss(model(scene), scene, cfg)
    assert set(losses) == set(LOSS_KEYS) and all(v.dim() == 0 for v in losses.values())
    expected = (losses["motion"] + 0.3 * losses["motion_cls"] + 2.0 * losses["fla"] + 1.5 * losses["plan"]
                + 0.2 * losses["plan_cls"])
    assert losses["total"].item() == pytest.approx(expected.item(), rel=1e-5)
    assert losses["agents_supervised"].item() == 2 * 7 and losses["fla"] > 0

    empty = make_scene(present=())
    empty["ego_future_valid"][:] = False
    losses = imitation_loss(model(empty), empty)
    assert all(torch.isfinite(v) for v in losses.values())
    for key in ("total", "motion", "motion_cls", "fla", "plan", "plan_cls", "agents_supervised"):
        assert losses[key].item() == 0, key


def test_score_supervision_only_when_switched_on():
    torch.manual_seed(0)
    model = make_model(ModelConfig(dropout=0.0))
    scene = make_scene()
    head = model.elai.score_mlp.fc2.weight

    off = imitation_loss(model(scene), scene, LossConfig(motion=0, motion_cls=0, fla=0, plan=0, plan_cls=0))
    assert off["score"] > 0 and off["total"] == 0 and not off["score"].requires_grad
    off["total"].backward()
    assert head.grad is None or torch.all(head.grad == 0)
    model.zero_grad()

    on = imitation_loss(model(scene), scene, LossConfig(motion=0, motion_cls=0, fla=0, plan=0, plan_cls=0, score=1.0))
    assert on["total"].item() == pytest.approx(on["score"].item())
    on["total"].backward()
    assert head.grad.abs().sum() > 0


def test_topk_recall_by_hand():
    critical = torch.zeros(2, NUM_AGENTS)
    critical[0, [1, 4]] = 1.0
    critical[1, 3] = 0.6
    critical[1, 5] = 0.4  # below the threshold: not critical
    index = torch.tensor([[1, 2, 4], [0, 3, 5]])
    valid = torch.tensor([[True, True, False], [True, True, True]])  # slot 4 picked but invalid: no hit
    hits, total = topk_hits(index, valid, critical)
    assert (hits.item(), total.item()) == (2, 3)
    assert topk_recall(index, valid, critical).item() == pytest.approx(2 / 3)
    assert math.isnan(topk_recall(index, valid, torch.zeros(2, NUM_AGENTS)).item())


@pytest.mark.parametrize("detach", [True, False])
def test_few_adam_steps_reduce_the_loss_on_a_fixed_batch(detach):
    torch.manual_seed(0)
    model = make_model(ModelConfig(dropout=0.0))
    scene = make_scene(batch=4, seed=1)
    scene["ego_future"][..., 1] = torch.linspace(0.0, 3.0, 6)  # a lane change the prior does not give
    cfg = LossConfig(detach_fla_weights=detach)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    history = []
    for _ in range(25):
        losses = imitation_loss(model(scene), scene, cfg)
        opt.zero_grad()
        losses["total"].backward()
        opt.step()
        history.append(losses["total"].item())
    assert all(math.isfinite(v) for v in history)
    assert history[-1] < 0.7 * history[0] and min(history[-5:]) < min(history[:5])


def test_smooth_l1_matches_torch_on_a_random_case():
    torch.manual_seed(0)
    traj = torch.randn(3, 6, 2) * 3
    target = torch.randn(6, 2) * 3
    valid = torch.ones(6, dtype=torch.bool)
    out = wta_loss(traj, torch.zeros(3), target, valid, smooth_l1_beta=0.5)
    best = (traj - target).norm(dim=-1).mean(-1).argmin()
    assert out.best_mode.item() == best.item()
    ref = F.smooth_l1_loss(traj[best], target, beta=0.5, reduction="none").sum(-1).mean()
    assert out.reg.item() == pytest.approx(ref.item(), rel=1e-6)


def test_soft_mode_target_by_hand():
    # two modes at constant offsets 1 m and 3 m from the target: ADE 1 and 3
    target = torch.zeros(1, 2, 2)
    traj = torch.stack([torch.full((2, 2), 1.0 / math.sqrt(2)), torch.full((2, 2), 3.0 / math.sqrt(2))])[None]
    logits = torch.tensor([[0.3, -0.2]])
    valid = torch.ones(1, 2, dtype=torch.bool)
    hard = wta_loss(traj, logits, target, valid)
    soft = wta_loss(traj, logits, target, valid, cls_temperature=2.0)
    log_p = torch.log_softmax(logits, -1)[0]
    assert hard.cls.item() == pytest.approx(-log_p[0].item(), rel=1e-6)
    weights = torch.softmax(torch.tensor([-1.0, -3.0]) / 2.0, 0)
    assert soft.cls.item() == pytest.approx(-(weights * log_p).sum().item(), rel=1e-6)
    assert torch.equal(hard.reg, soft.reg) and torch.equal(hard.best_mode, soft.best_mode)
