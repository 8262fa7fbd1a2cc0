"""A tiny PPO fine-tune end to end from a tiny pretrained model, and --resume continuing frames and optimizer."""

import json

import pytest
import torch

from focalad_rl.checkpoint import load_training_state, save_checkpoint
from focalad_rl.cli import main
from focalad_rl.model import FocalAD, ModelConfig

TINY = ModelConfig(hidden_dim=16, heads=2, encoder_layers=1, decoder_layers=1)
ARGS = ["--set", "duration=3.0", "--set", "ppo.frames_per_batch=16", "--set", "ppo.minibatch_size=8",
        "--set", "ppo.num_envs=2", "--set", "ppo.critic_warmup_iters=1", "--set", "ppo.imitation_coeff=0",
        "--set", "checkpoint_every=1", "--set", "progress=false", "--set", "threads=1"]


@pytest.fixture()
def pretrained(tmp_path):
    torch.manual_seed(0)
    return save_checkpoint(tmp_path / "pretrained", FocalAD(TINY), meta={"command": "test"})


def test_tiny_finetune_runs_and_resumes(pretrained, tmp_path):
    run = tmp_path / "ft"
    common = ["finetune", "--init", str(pretrained), "--out", str(run), *ARGS]
    assert main([*common, "--set", "ppo.total_frames=32"]) == 0
    metrics = json.loads((run / "metrics.json").read_text())
    first = metrics["history"]
    assert [h["frames"] for h in first] == [16, 32] and first[0]["warmup"] and not first[1]["warmup"]
    assert all(h["skipped_steps"] == 0 for h in first)
    assert first[0]["kl_prior"] == pytest.approx(0.0, abs=1e-6)  # warm-up leaves the actor at the prior
    steps_before = load_training_state(run / "checkpoints" / "last")["optimizer"]["state"]
    assert steps_before, "optimizer state was saved"

    assert main([*common, "--set", "ppo.total_frames=48", "--resume"]) == 0
    resumed = json.loads((run / "metrics.json").read_text())["history"]
    assert [h["frames"] for h in resumed] == [16, 32, 48]
    state = load_training_state(run / "checkpoints" / "last")
    step_counts = [float(s["step"]) for s in state["optimizer"]["state"].values()]
    before = [float(s["step"]) for s in steps_before.values()]
    assert max(step_counts) > max(before), "the optimizer continued from its saved state"


def test_critic_warmup_leaves_the_actor_untouched(pretrained, tmp_path):
    from safetensors.torch import load_file

    run = tmp_path / "warm"
    assert main(["finetune", "--init", str(pretrained), "--out", str(run), *ARGS, "--set", "ppo.total_frames=16",
                 "--set", "ppo.critic_warmup_iters=1"]) == 0
    before = load_file(str(pretrained / "model.safetensors"))
    after = load_file(str(run / "checkpoints" / "last" / "model.safetensors"))
    assert all(torch.equal(before[k], after[k]) for k in before), "the critic's warm-up moved the backbone"
    heads = {k for k in after if k.startswith("actor_critic.module.2")}
    assert heads, "the value head was saved"
