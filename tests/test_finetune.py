"""A tiny PPO fine-tune end to end from a tiny pretrained model: per-group learning rates, a frozen backbone,
--resume continuing frames, optimizer, prior and return statistics, and the checkpoint's policy as evaluated."""

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import TINY
from safetensors.torch import load_file

import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids)
from focalad_rl import scene as S
from focalad_rl.checkpoint import load_checkpoint, load_training_state, save_checkpoint
from focalad_rl.cli import main
from focalad_rl.evaluation.policies import FocalADPolicy
from focalad_rl.model import FocalAD

ROOT = Path(__file__).resolve().parents[1]
ARGS = ["--set", "duration=3.0", "--set", "ppo.frames_per_batch=16", "--set", "ppo.minibatch_size=8",
        "--set", "ppo.num_envs=2", "--set", "ppo.critic_warmup_iters=1", "--set", "ppo.eval_episodes=1",
        "--set", "checkpoint_every=1", "--set", "progress=false", "--set", "threads=1", "--set", "device=cpu"]
#: three different base rates, so a schedule that set every group to the actor's rate shows
RATES = {"actor": 3e-4, "log_std": 2e-4, "critic": 1e-3}
LR_ARGS = ["--set", f"ppo.lr={RATES['actor']}", "--set", f"ppo.log_std_lr={RATES['log_std']}",
           "--set", f"ppo.critic_lr={RATES['critic']}"]


@pytest.fixture()
def pretrained(tmp_path):
    torch.manual_seed(0)
    return save_checkpoint(tmp_path / "pretrained", FocalAD(TINY), meta={"command": "test"})


def _group_rates(state) -> dict:
    return {g["name"]: g["lr"] for g in state["optimizer"]["param_groups"]}


def test_tiny_finetune_runs_and_resumes(pretrained, tmp_path):
    run = tmp_path / "ft"
    common = ["finetune", "--init", str(pretrained), "--out", str(run), *ARGS, *LR_ARGS]
    assert main([*common, "--set", "ppo.total_frames=32"]) == 0
    metrics = json.loads((run / "metrics.json").read_text())
    first = metrics["history"]
    assert [h["frames"] for h in first] == [16, 32] and first[0]["warmup"] and not first[1]["warmup"]
    assert all(h["skipped_steps"] == 0 for h in first)
    assert "kl_prior" not in first[0] and "loss_policy" not in first[0]  # warm-up fits the critic alone
    assert first[1]["kl_prior"] >= 0 and first[1]["gradient_steps"] == 2 * 4  # 2 minibatches x 4 epochs
    # every group decays from its own base rate: progress 0 at batch 1, 16/32 at batch 2
    assert first[0]["lr"] == pytest.approx(RATES)
    assert first[1]["lr"] == pytest.approx({k: v * 0.5 for k, v in RATES.items()})
    state = load_training_state(run / "checkpoints" / "last")
    assert _group_rates(state) == pytest.approx({k: v * 0.5 for k, v in RATES.items()})
    assert {g["name"]: g["base_lr"] for g in state["optimizer"]["param_groups"]} == RATES
    assert [e["iteration"] for e in metrics["evaluations"]] == [2]  # the final held-out evaluation, both policies
    assert metrics["evaluations"][0]["deterministic_episodes"] == metrics["evaluations"][0]["stochastic_episodes"]
    assert state["return_scale"]["count"] == 32 and state["return_scale"]["var"] > 0

    # the backbone stays frozen; the head and the critic moved
    before = load_file(str(pretrained / "model.safetensors"))
    _, info, extra = load_checkpoint(run / "checkpoints" / "last")
    after = load_file(str(run / "checkpoints" / "last" / "model.safetensors"))
    assert all(torch.equal(before[k], after[k]) for k in before), "PPO moved the frozen backbone"
    assert set(info["extra_modules"]) == {"refinement", "value_head"}
    assert extra["refinement.net.4.weight"].abs().max() > 0, "the actor's update reached the head"
    head_at_stop = {k: v.clone() for k, v in extra.items() if k.startswith("refinement.")}

    assert main([*common, "--set", "ppo.total_frames=48", "--resume"]) == 0
    resumed = json.loads((run / "metrics.json").read_text())["history"]
    assert [h["frames"] for h in resumed] == [16, 32, 48]
    assert resumed[2]["lr"] == pytest.approx({k: v * (1 - 32 / 48) for k, v in RATES.items()})
    after_resume = load_training_state(run / "checkpoints" / "last")
    steps = [float(s["step"]) for s in after_resume["optimizer"]["state"].values()]
    assert max(steps) > max(float(s["step"]) for s in state["optimizer"]["state"].values())
    assert after_resume["return_scale"]["count"] == 32 + 16, "return statistics continued, not restarted"
    # the prior is still the head before the first update, not a copy of the head the resume loaded
    assert all(torch.equal(after_resume["prior"][k], state["prior"][k]) for k in state["prior"])
    assert not torch.equal(after_resume["prior"]["net.4.weight"], head_at_stop["refinement.net.4.weight"])
    assert after_resume["prior"]["net.4.weight"].abs().max() == 0


@pytest.fixture()
def warmup_only(pretrained, tmp_path):
    """A fine-tune that only warmed the critic up: its checkpoint carries a refinement head still at zero."""
    run = tmp_path / "warm"
    assert main(["finetune", "--init", str(pretrained), "--out", str(run), *ARGS, "--set", "ppo.total_frames=16",
                 "--set", "ppo.critic_warmup_iters=1"]) == 0
    return run / "checkpoints" / "last"


def _observations(n: int = 3, seed: int = 500_321) -> list:
    env = gym.make("focalad/nominal-v0", config={"duration": 3.0})
    obs, _ = env.reset(seed=seed)
    seen = [obs]
    straight = np.stack([10.0 * np.arange(1, 7) * 0.5, np.zeros(6)], -1).reshape(-1).astype(np.float32)
    for _ in range(n - 1):
        obs, *_ = env.step(straight)  # 10 m/s down the lane
        seen.append(obs)
    return seen


def test_checkpoint_policy_applies_its_refinement_head(pretrained, warmup_only):
    _, info, extra = load_checkpoint(warmup_only)
    assert extra["value_head.net.0.weight"].abs().max() > 0 and extra["refinement.net.4.weight"].abs().max() == 0
    assert info["meta"]["head"]["refinement"] == ["acceleration"]
    observations = _observations()
    plain, tuned = FocalADPolicy(pretrained), FocalADPolicy(warmup_only)
    for obs in observations:  # a zero head executes the pretrained plan exactly
        np.testing.assert_array_equal(tuned.act(obs), plain.act(obs))

    with torch.no_grad():
        tuned._refinement.net[-1].bias[0] = -4.0  # the acceleration output: brake at 4 m/s²
    for obs in observations:
        braked, base = tuned.act(obs).reshape(6, 2), plain.act(obs).reshape(6, 2)
        assert (braked[:, 0] <= base[:, 0] + 1e-6).all() and braked[-1, 0] < base[-1, 0] - 1.0
        np.testing.assert_array_equal(braked[:, 1], base[:, 1])  # longitudinal only: y untouched

    runs = [[FocalADPolicy(warmup_only, stochastic=True, seed=seed) for _ in range(2)] for seed in (3, 4)]
    actions = [[np.stack([p.act(obs) for obs in observations]) for p in pair] for pair in runs]
    np.testing.assert_array_equal(actions[0][0], actions[0][1])  # same seed: the same draws
    assert not np.array_equal(actions[0][0], actions[1][0])  # another seed: other draws
    deterministic = np.stack([FocalADPolicy(warmup_only).act(obs) for obs in observations])
    assert not np.array_equal(actions[0][0], deterministic)  # σ = 1 m/s² noise reaches the waypoints


def test_a_gap_reading_lane_head_round_trips_and_a_mismatched_resume_is_refused(pretrained, tmp_path, capsys):
    run = tmp_path / "gaps"
    head_args = ["--set", "ppo.head.lane_change=true", "--set", "ppo.head.gap_features=true",
                 "--set", "ppo.head.cut_in_features=true", "--set", "ppo.head.reach_features=true"]
    assert main(["finetune", "--init", str(pretrained), "--out", str(run), *ARGS, *head_args,
                 "--set", "ppo.total_frames=16"]) == 0
    checkpoint = run / "checkpoints" / "last"
    _, info, _ = load_checkpoint(checkpoint)
    assert all(info["meta"]["head"][k] for k in ("gap_features", "cut_in_features", "reach_features", "lane_change"))
    plain, tuned = FocalADPolicy(pretrained), FocalADPolicy(checkpoint)
    for obs in _observations():  # evaluation computes the gaps from the scene; a zero head is the pretrained plan
        np.testing.assert_array_equal(tuned.act(obs), plain.act(obs))
    with torch.no_grad():
        tuned._refinement.net[-1].weight.normal_()  # a trained head reads the gaps: moving a car changes its plan
    scene = S.scene_from_observation(_observations(1)[0]).unsqueeze(0)
    out = tuned._model(scene)
    moved = scene.clone()
    moved["agents_valid"][:] = False  # no traffic: every gap reads empty
    assert not torch.equal(tuned._refinement.distribution(out, scene).mean,
                           tuned._refinement.distribution(out, moved).mean)
    # experiments/finetune_recipes/with_lane_safety.py: same weights, the spec gains the mask; the copy acts
    safe = tmp_path / "safe" / "checkpoints" / "last"
    script = ROOT / "experiments" / "finetune_recipes" / "with_lane_safety.py"
    subprocess.run([sys.executable, str(script), str(checkpoint), str(safe)], check=True, capture_output=True)
    assert load_checkpoint(safe)[1]["meta"]["head"]["lane_safety"] is True
    assert FocalADPolicy(safe).act(_observations(1)[0]).shape == (12,)
    code = main(["finetune", "--init", str(pretrained), "--out", str(run), *ARGS,
                 "--set", "ppo.head.lane_change=true", "--set", "ppo.total_frames=32", "--resume"])
    assert code == 2 and "gap_features" in capsys.readouterr().err


def test_a_tiny_finetune_in_a_stock_env_trains_and_evaluates_there(pretrained, tmp_path):
    """finetune --set env_id=focalad/stock-highway-fast-v0: highway-env's traffic behind our interface, no
    adversary (no pool, no curriculum); the evaluation during training plays the stock env."""
    run = tmp_path / "stock"
    assert main(["finetune", "--config", str(ROOT / "configs" / "finetune_stock.yaml"), "--init", str(pretrained),
                 "--out", str(run), *ARGS, "--set", "ppo.total_frames=32", "--set", "ppo.anchor_coeff=0",
                 "--set", "ppo.head.lane_safety=false"]) == 0
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["config"]["env_id"] == "focalad/stock-highway-fast-v0" and metrics["frames"] == 32
    assert set(metrics["evaluations"][-1]) >= {"deterministic_failure_stock-highway-fast"}
    assert not any(k.endswith("_failure_nominal") for k in metrics["evaluations"][-1])


def test_a_stock_finetune_refuses_what_needs_an_adversary():
    from focalad_rl.algos.finetune import FinetuneConfig
    from focalad_rl.config import ConfigError, load_config

    path = ROOT / "configs" / "finetune_stock.yaml"
    config = load_config(FinetuneConfig, path)
    assert config.stock == "highway-fast-v0" and config.env == {} and config.env_config() == {"duration": 30.0}
    assert config.eval_suites() == ("stock:highway-fast-v0",)
    for bad in ("pool.enabled=true", "difficulties=[0.5]"):
        with pytest.raises(ConfigError, match="has no adversary"):
            load_config(FinetuneConfig, path, [bad])


def test_a_gap_net_with_its_own_step_holds_it_while_the_others_decay_and_a_resume_without_it_is_refused(
        pretrained, tmp_path, capsys):
    run = tmp_path / "gap-lr"
    common = ["finetune", "--init", str(pretrained), "--out", str(run), *ARGS, *LR_ARGS,
              "--set", "ppo.head.learned_gaps=true", "--set", "ppo.head.lane_query=true"]
    assert main([*common, "--set", "ppo.gap_lr=1e-3", "--set", "ppo.total_frames=32"]) == 0
    history = json.loads((run / "metrics.json").read_text())["history"]
    assert [h["lr"]["gaps"] for h in history] == pytest.approx([1e-3, 1e-3])  # constant ...
    assert history[1]["lr"]["actor"] == pytest.approx(RATES["actor"] * 0.5)  # ... while the head's decays
    assert history[1]["grad_norm_gaps"] > 0
    state = load_training_state(run / "checkpoints" / "last")
    sizes = {g["name"]: len(g["params"]) for g in state["optimizer"]["param_groups"]}
    _, _, extra = load_checkpoint(run / "checkpoints" / "last")
    gap_tensors = [k for k in extra if k.startswith("refinement.gap_net.")]
    assert sizes["gaps"] == len(gap_tensors) > 0  # every gap-net tensor is in its own group, none in the head's
    assert sizes["actor"] == len([k for k in extra if k.startswith("refinement.") and k not in gap_tensors
                                  and k != "refinement.log_std"])
    code = main([*common, "--set", "ppo.total_frames=48", "--resume"])
    assert code == 2 and "ppo.gap_lr" in capsys.readouterr().err


def test_the_anchor_acts_only_from_anchor_from_frames(pretrained, tmp_path, monkeypatch):
    from tensordict import TensorDict

    from focalad_rl.algos import finetune as finetune_module

    def calm_states(actor_critic, *args, **kwargs):  # the anchor's states without a dataset: 8 empty scenes
        return TensorDict(actor_critic.backbone(S.empty_scene((8,))), batch_size=[8])

    monkeypatch.setattr(finetune_module, "anchor_states", calm_states)
    run = tmp_path / "late-anchor"
    assert main(["finetune", "--init", str(pretrained), "--out", str(run), *ARGS, "--set", "ppo.total_frames=48",
                 "--set", "ppo.anchor_coeff=0.5", "--set", "ppo.anchor_from_frames=32"]) == 0
    history = json.loads((run / "metrics.json").read_text())["history"]
    assert [h["frames"] for h in history] == [16, 32, 48] and history[0]["warmup"]
    assert "anchor_kl" not in history[1] and "grad_norm_anchor" not in history[1]  # 16 frames in: not yet
    assert history[2]["anchor_kl"] >= 0 and history[2]["grad_norm_anchor"] >= 0  # from 32 frames on


def test_a_learning_backbone_with_hindsight_scores_trains_and_a_resume_with_other_parts_is_refused(
        pretrained, tmp_path, capsys):
    run = tmp_path / "e2e"
    e2e = ["finetune", "--init", str(pretrained), "--out", str(run), *ARGS, "--set", "ppo.head.action=executed"]
    assert main([*e2e, "--set", "ppo.head.train=[head, elai]", "--set", "ppo.total_frames=32",
                 "--set", "ppo.hindsight_score_coeff=1.0"]) == 0
    history = json.loads((run / "metrics.json").read_text())["history"]
    assert 0 < history[1]["hindsight_labelled"] <= 1 and 0 <= history[1]["hindsight_critical"] <= 1
    assert history[1]["hindsight_bce"] > 0 and history[1]["grad_norm_hindsight_score"] > 0  # it reaches ELAI
    before = load_file(str(pretrained / "model.safetensors"))
    after = load_file(str(run / "checkpoints" / "last" / "model.safetensors"))
    moved = {k.split(".")[0] for k in before if not torch.equal(before[k], after[k])}
    assert moved == {"elai"}, moved  # only the part named learned
    capsys.readouterr()
    code = main([*e2e, "--set", "ppo.head.train=[head]", "--set", "ppo.total_frames=48", "--resume"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--resume with ppo.head.train=['head']" in err[0], err
    assert "trained with ['head', 'elai']" in err[0]
    assert load_training_state(run / "checkpoints" / "last")["frames"] == 32  # the refused resume lost nothing
