"""FocalAD model: output contract, ELAI top-k masking and refinement equations, empty scenes, the baseline."""

import pytest
import torch

from focalad_rl.config import ConfigError, load_config
from focalad_rl.losses import imitation_loss
from focalad_rl.model import ABSENT_SCORE, ELAI, OUTPUT_KEYS, FocalAD, ModelConfig, make_model
from focalad_rl.model.elai import refine_queries, select_topk, topk_weights
from focalad_rl.scene import (
    HISTORY_FRAMES,
    LANE_POINTS,
    MOTION_STEPS,
    NUM_AGENTS,
    PLAN_STEPS,
    POLICY_DT,
    empty_scene,
)


def make_scene(batch=2, present=(0, 3, 5, 8, 9, 12, 15), lanes=3, seed=0):
    """A highway-like scene: ego at 25 m/s, agents on three lanes, straight lanes, constant-velocity futures."""
    g = torch.Generator().manual_seed(seed)
    s = empty_scene((batch,), with_data=True)
    t_hist = (torch.arange(HISTORY_FRAMES) - (HISTORY_FRAMES - 1)) * POLICY_DT  # -1.5 … 0 s
    speed = 25.0
    s["ego_hist"][..., 0] = speed * t_hist
    s["ego_hist"][..., 2] = 1.0
    s["ego_hist"][..., 4] = speed
    s["ego_hist"][..., 6:8] = torch.tensor([5.0, 2.0])
    s["ego_status"][:] = torch.tensor([speed, 0.0, 0.0, 0.1, 0.0, 30.0])
    idx = list(present)
    x0 = torch.rand(batch, len(idx), generator=g) * 80 - 40
    y0 = (torch.randint(-1, 2, (batch, len(idx)), generator=g) * 4.0)
    v = 20 + torch.rand(batch, len(idx), generator=g) * 10
    rel_v = v - speed
    s["agents"][:, idx, :, 0] = x0[..., None] + rel_v[..., None] * t_hist
    s["agents"][:, idx, :, 1] = y0[..., None]
    s["agents"][:, idx, :, 2] = 1.0
    s["agents"][:, idx, :, 4] = rel_v[..., None]
    s["agents"][:, idx, :, 6:8] = torch.tensor([5.0, 2.0])
    s["agents_valid"][:, idx] = True
    t_motion = torch.arange(1, MOTION_STEPS + 1) * POLICY_DT
    s["agents_future"][:, idx, :, 0] = x0[..., None] + rel_v[..., None] * t_motion
    s["agents_future"][:, idx, :, 1] = y0[..., None]
    s["agents_future_valid"][:, idx] = True
    s["ego_future"][..., 0] = speed * torch.arange(1, PLAN_STEPS + 1) * POLICY_DT
    s["ego_future_valid"][:] = True
    xs = torch.linspace(-50, 100, LANE_POINTS)
    for m in range(lanes):
        s["map"][:, m, :, 0] = xs
        s["map"][:, m, :, 1] = (m - 1) * 4.0
        s["map"][:, m, :, 2] = 1.0
        s["map_valid"][:, m] = True
    if idx:
        s["critical"][:, idx[0]] = 1.0
    return s


def test_output_keys_shapes_and_dtypes():
    cfg = ModelConfig()
    model = make_model(cfg)
    out = model(make_scene(batch=3))
    b, n, d, k = 3, NUM_AGENTS, model.feature_dim, cfg.top_k
    expected = {"plan_traj": (b, 6, PLAN_STEPS, 2), "plan_logits": (b, 6), "motion_traj": (b, n, 6, MOTION_STEPS, 2),
                "motion_logits": (b, n, 6), "scores": (b, n), "topk_index": (b, k), "topk_valid": (b, k),
                "alpha": (b, k), "h_ego_prime": (b, d), "c_ego": (b, d), "topk_aggregate": (b, d),
                "topk_tokens": (b, k, d), "topk_motion": (b, k, MOTION_STEPS, 2), "ego_feature": (b, d),
                "agent_features": (b, n, d), "agents_present": (b, n), "agent_motion": (b, n, MOTION_STEPS, 2)}
    assert set(out.keys()) == set(OUTPUT_KEYS) == set(expected)
    assert out.batch_size == torch.Size([3])
    for key, shape in expected.items():
        assert tuple(out[key].shape) == shape, key
    assert out["topk_index"].dtype == torch.int64 and out["topk_valid"].dtype == torch.bool
    assert out["agents_present"].dtype == torch.bool
    present = out["agents_present"]
    assert torch.equal(present, make_scene(batch=3)["agents_valid"][..., -1].bool()) and (~present).any()
    assert torch.all(out["agent_features"][~present] == 0) and torch.all(out["agent_motion"][~present] == 0)
    # the top-k picks' motion is their rows of every agent's likeliest motion
    picks = out["topk_index"][..., None, None].expand(-1, -1, MOTION_STEPS, 2)
    assert torch.equal(out["topk_motion"], out["agent_motion"].gather(1, picks)
                       * out["topk_valid"][..., None, None].float())
    assert all(torch.isfinite(out[key]).all() for key in expected if out[key].is_floating_point())
    assert d == cfg.hidden_dim


def test_trajectories_start_near_constant_velocity():
    # the untrained head predicts residuals on top of v·t, so the plan already moves forward at ~25 m/s
    torch.manual_seed(0)
    out = make_model().eval()(make_scene())
    expected_x = 25.0 * torch.arange(1, PLAN_STEPS + 1) * POLICY_DT
    assert (out["plan_traj"][..., 0] - expected_x).abs().max() < 4.0


def test_topk_tokens_are_the_selected_agents_features_best_first_and_zero_on_padding():
    torch.manual_seed(0)
    model = make_model(ModelConfig(top_k=5)).eval()
    scene = make_scene(present=(2, 7, 11))  # 3 of k = 5 picks are real
    with torch.no_grad():
        out = model(scene)
    tokens, valid = out["topk_tokens"], out["topk_valid"]
    assert valid.sum(-1).tolist() == [3, 3] and torch.all(tokens[~valid] == 0) and torch.all(tokens[valid].abs().sum(-1) > 0)
    # their α-weighted sum is ELAI's aggregate: the tokens are what the aggregate mixes, one by one
    torch.testing.assert_close((out["alpha"].unsqueeze(-1) * tokens).sum(1), out["topk_aggregate"])


def test_topk_motion_is_each_pick_s_most_likely_mode_best_first_and_zero_on_padding():
    torch.manual_seed(0)
    model = make_model(ModelConfig(top_k=5)).eval()
    with torch.no_grad():
        out = model(make_scene(present=(2, 7, 11)))
    motion, valid = out["topk_motion"], out["topk_valid"]
    assert torch.all(motion[~valid] == 0)
    for b in range(2):
        for j in range(3):
            slot = out["topk_index"][b, j]
            mode = out["motion_logits"][b, slot].argmax()
            torch.testing.assert_close(motion[b, j], out["motion_traj"][b, slot, mode])
    # the no-ELAI twin picks nothing, so it has no focal motion to offer
    sparse = make_model(ModelConfig(top_k=5, use_elai=False)).eval()
    with torch.no_grad():
        assert torch.all(sparse(make_scene(present=(2, 7, 11)))["topk_motion"] == 0)


def test_topk_masks_absent_agents_with_fewer_than_k_present():
    torch.manual_seed(0)
    model = make_model(ModelConfig(top_k=5)).eval()
    out = model(make_scene(present=(2, 7, 11)))
    assert out["topk_valid"].sum(-1).tolist() == [3, 3]
    for b in range(2):
        picked = out["topk_index"][b][out["topk_valid"][b]].tolist()
        assert sorted(picked) == [2, 7, 11]
        assert torch.all(out["topk_valid"][b][:3])  # present ones ranked first
    alpha = out["alpha"]
    assert torch.allclose(alpha.sum(-1), torch.ones(2))
    assert torch.all(alpha[~out["topk_valid"]] == 0)
    absent = torch.ones(NUM_AGENTS, dtype=torch.bool)
    absent[[2, 7, 11]] = False
    assert torch.all(out["scores"][:, absent] == ABSENT_SCORE)
    # alpha is the softmax of the selected scores
    selected = out["scores"].gather(1, out["topk_index"][:, :3])
    assert torch.allclose(alpha[:, :3], torch.softmax(selected, -1), atol=1e-6)


def test_select_topk_never_picks_absent_even_with_higher_raw_score():
    scores = torch.tensor([[5.0, 1.0, 9.0, 2.0, 3.0]])
    present = torch.tensor([[False, True, False, True, True]])
    index, valid, alpha = select_topk(scores, present, k=4)
    assert index[0, :3].tolist() == [4, 3, 1] and valid[0].tolist() == [True, True, True, False]
    assert torch.allclose(alpha[0, :3], torch.softmax(torch.tensor([3.0, 2.0, 1.0]), 0))
    assert alpha[0, 3] == 0
    _, valid, alpha = select_topk(scores, torch.zeros_like(present), k=3)
    assert not valid.any() and torch.all(alpha == 0)


def test_refine_queries_equations_by_hand():
    b, n, km, kp, d = 1, 4, 2, 3, 3
    q_motion = torch.randn(b, n, km, d)
    q_plan = torch.randn(b, kp, d)
    h_enc = torch.randn(b, n, d)
    h_enc[0, 2] = torch.tensor([1.0, 2.0, 3.0])
    h_enc[0, 0] = torch.tensor([-1.0, 0.0, 4.0])
    index = torch.tensor([[2, 0]])
    alpha = torch.tensor([[0.75, 0.25]])
    weight = topk_weights(index, alpha, n)
    assert weight.tolist() == [[0.25, 0.0, 0.75, 0.0]]
    h_ego_prime = torch.tensor([[0.5, -0.5, 2.0]])
    new_m, new_p = refine_queries(q_motion, q_plan, h_enc, weight, h_ego_prime, gamma=2.0, beta=0.5)
    delta = new_m - q_motion
    assert torch.allclose(delta[0, 2], torch.tensor([1.5, 3.0, 4.5]).expand(km, d))  # 2·0.75·h
    assert torch.allclose(delta[0, 0], torch.tensor([-0.5, 0.0, 2.0]).expand(km, d))  # 2·0.25·h
    assert torch.all(delta[0, [1, 3]] == 0)
    assert torch.allclose(new_p - q_plan, torch.tensor([0.25, -0.25, 1.0]).expand(kp, d))


def test_elai_module_refines_only_topk_rows_by_gamma_alpha_h():
    torch.manual_seed(0)
    cfg = ModelConfig(top_k=3, gamma=0.7, beta=1.3)
    elai = ELAI(cfg).eval()
    scene = make_scene(batch=2, present=(1, 4, 6, 9, 13))
    agents_now, present, ego_now = scene["agents"][:, :, -1], scene["agents_valid"][:, :, -1], scene["ego_hist"][:, -1]
    q_motion = torch.randn(2, NUM_AGENTS, cfg.hidden_dim)
    q_plan = torch.randn(2, cfg.plan_modes, cfg.hidden_dim)
    out = elai(agents_now, present, ego_now, q_motion, q_plan)
    for b in range(2):
        delta = out.q_motion[b] - q_motion[b]
        top = out.topk_index[b]
        expected = 0.7 * out.alpha[b, :, None] * out.h_enc[b, top]
        assert torch.allclose(delta[top], expected, atol=1e-5)
        others = torch.ones(NUM_AGENTS, dtype=torch.bool)
        others[top] = False
        assert torch.all(delta[others] == 0)
    assert torch.allclose(out.q_plan - q_plan, 1.3 * out.h_ego_prime[:, None], atol=1e-5)
    assert torch.allclose(out.topk_aggregate, (out.alpha[..., None] * out.h_enc.gather(
        1, out.topk_index[..., None].expand(-1, -1, cfg.hidden_dim))).sum(1), atol=1e-6)
    # h_ego' = MLP([h_ego ‖ Σ α h^N])
    assert torch.allclose(out.h_ego_prime, elai.ego_mlp(torch.cat([out.h_ego, out.topk_aggregate], -1)))


@pytest.mark.parametrize("decoder_layers", [0, 1])
def test_no_agents_no_lanes_gives_finite_outputs_and_gradients(decoder_layers):
    torch.manual_seed(0)
    model = make_model(ModelConfig(decoder_layers=decoder_layers))
    scene = make_scene(present=(), lanes=0)
    out = model(scene)
    for key in OUTPUT_KEYS:
        if out[key].is_floating_point():
            assert torch.isfinite(out[key]).all(), key
    assert not out["topk_valid"].any() and torch.all(out["alpha"] == 0)
    assert torch.all(out["c_ego"] == 0) and torch.all(out["topk_aggregate"] == 0)
    losses = imitation_loss(out, scene)
    losses["total"].backward()
    assert losses["motion"] == 0 and losses["fla"] == 0 and losses["plan"] > 0
    assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)


@pytest.mark.parametrize("decoder_layers", [0, 1])
def test_absent_agents_and_lanes_do_not_influence_the_plan(decoder_layers):
    torch.manual_seed(0)
    model = make_model(ModelConfig(decoder_layers=decoder_layers)).eval()
    scene = make_scene(present=(0, 5), lanes=2)
    other = scene.clone()
    other["agents"][:, 1:5] = torch.randn_like(other["agents"][:, 1:5]) * 30  # absent slots: garbage
    other["map"][:, 4:] = torch.randn_like(other["map"][:, 4:]) * 30  # absent lanes: garbage
    a, b = model(scene), model(other)
    for key in ("plan_traj", "plan_logits", "h_ego_prime", "c_ego", "topk_aggregate", "ego_feature"):
        assert torch.allclose(a[key], b[key], atol=1e-5), key


def test_batch_of_one_no_grad_eval_is_deterministic_and_unbatched_works():
    torch.manual_seed(0)
    model = make_model().eval()
    scene = make_scene(batch=1)
    with torch.no_grad():
        a, b = model(scene), model(scene)
    assert torch.equal(a["plan_traj"], b["plan_traj"]) and torch.equal(a["motion_traj"], b["motion_traj"])
    with torch.inference_mode():
        single = model(scene[0])
    assert single.batch_size == torch.Size([]) and tuple(single["plan_traj"].shape) == (6, PLAN_STEPS, 2)
    assert torch.allclose(single["plan_traj"], a["plan_traj"][0], atol=1e-5)
    model.train()
    c = model(scene)
    assert not torch.equal(c["plan_traj"], a["plan_traj"])  # dropout is active in train mode


def test_no_elai_baseline_runs_with_placeholder_fields():
    torch.manual_seed(0)
    cfg = ModelConfig(use_elai=False)
    model = make_model(cfg)
    assert model.elai is None
    assert sum(p.numel() for p in model.parameters()) < sum(p.numel() for p in FocalAD().parameters())
    scene = make_scene(present=(1, 2))
    out = model(scene)
    assert tuple(out["plan_traj"].shape) == (2, 6, PLAN_STEPS, 2)
    assert not out["topk_valid"].any() and torch.all(out["alpha"] == 0)
    assert torch.all(out["h_ego_prime"] == 0) and tuple(out["topk_index"].shape) == (2, cfg.top_k)
    assert torch.all(out["scores"][:, [1, 2]] == 0) and torch.all(out["scores"][:, 0] == ABSENT_SCORE)
    losses = imitation_loss(out, scene)
    assert losses["fla"] == 0 and torch.isfinite(losses["total"]) and losses["motion"] > 0
    losses["total"].backward()


def test_model_config_bounds_and_divisibility():
    assert load_config(ModelConfig, None, ["top_k=3", "gamma=0.5"]).top_k == 3
    with pytest.raises(ConfigError, match="top_k"):
        load_config(ModelConfig, None, [f"top_k={NUM_AGENTS + 1}"])
    with pytest.raises(ConfigError, match="divisible"):
        ModelConfig(hidden_dim=64, heads=5)


def test_without_ego_history_only_the_current_ego_state_reaches_the_plan():
    torch.manual_seed(0)
    scene = make_scene(batch=1)
    changed = scene.clone()
    changed["ego_hist"][:, :-1] += 3.0  # a different past
    changed["ego_status"][:, 1:3] += torch.tensor([2.0, 0.3])  # measured acceleration and yaw rate
    for history, same in ((False, True), (True, False)):
        model = FocalAD(ModelConfig(ego_history=history)).eval()
        with torch.no_grad():
            a, b = model(scene)["plan_traj"], model(changed)["plan_traj"]
        assert torch.equal(a, b) is same
    current = scene.clone()
    current["ego_status"][:, 0] += 5.0  # the current speed still counts
    model = FocalAD(ModelConfig(ego_history=False)).eval()
    with torch.no_grad():
        assert not torch.equal(model(scene)["plan_traj"], model(current)["plan_traj"])
