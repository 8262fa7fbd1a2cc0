"""Collector backends (algos/collectors.py): a tiny two-iteration fine-tune on multisync and on a loopback Ray
cluster, and the check that matters for remote workers: after an update they act with the new weights."""

from __future__ import annotations

import json
import math

import pytest
import torch
from test_finetune import ARGS, TINY  # tests/ is on sys.path under pytest's default import mode

from focalad_rl.algos.actor import CHOICE_KEY, LOG_PROB_KEY, collection_policy, make_actor_critic
from focalad_rl.algos.collectors import make_collector
from focalad_rl.algos.finetune_env import env_factories, split_among_workers
from focalad_rl.algos.ppo_config import PPOConfig
from focalad_rl.checkpoint import save_checkpoint
from focalad_rl.cli import main
from focalad_rl.config import ConfigError
from focalad_rl.model import FocalAD

#: what every iteration of the tiny run must report as a finite number, and what the ones after the critic's
#: warm-up add (the actor's terms)
FINITE_KEYS = ("loss_critic", "frames_per_s", "episode_return", "collision_rate", "explained_variance")
ACTOR_KEYS = ("loss_policy", "kl_prior", "clip_fraction", "approx_kl")


@pytest.fixture()
def pretrained(tmp_path):
    torch.manual_seed(0)
    return save_checkpoint(tmp_path / "pretrained", FocalAD(TINY), meta={"command": "test"})


@pytest.fixture(scope="module")
def ray_cluster():
    """A local Ray on loopback for this module (2 CPUs, no dashboard), shut down afterwards."""
    ray = pytest.importorskip("ray", reason="ray is not installed (pip install -e .[distributed])")
    ray.init(address="local", num_cpus=2, include_dashboard=False)  # "local": never a cluster found in /tmp/ray
    yield ray
    ray.shutdown()


def _two_iterations(pretrained, tmp_path, backend: str) -> list[dict]:
    run = tmp_path / backend
    assert main(["finetune", "--init", str(pretrained), "--out", str(run), *ARGS,
                 "--set", f"ppo.collector={backend}", "--set", "ppo.num_workers=2",
                 "--set", "ppo.total_frames=32"]) == 0
    history = json.loads((run / "metrics.json").read_text())["history"]
    assert [h["frames"] for h in history] == [16, 32] and [h["batch"] for h in history] == [16, 16]
    assert history[0]["warmup"] and not history[1]["warmup"]
    for h in history:
        keys = FINITE_KEYS if h["warmup"] else (*FINITE_KEYS, *ACTOR_KEYS)
        bad = {k: h.get(k) for k in keys if not math.isfinite(h.get(k, math.nan))}
        assert not bad, f"{backend} iteration {h['iteration']}: non-finite metrics {bad}"
    return history


def test_multisync_finetune_two_iterations(pretrained, tmp_path):
    _two_iterations(pretrained, tmp_path, "multisync")


def test_ray_finetune_two_iterations(ray_cluster, pretrained, tmp_path):
    _two_iterations(pretrained, tmp_path, "ray")


@pytest.mark.parametrize("backend", ["multisync", "ray"])
def test_workers_act_with_the_updated_weights(backend, request):
    """Collected log-probs come from the weights of the last ``update_policy_weights_``, not the first ones."""
    if backend == "ray":
        request.getfixturevalue("ray_cluster")
    torch.manual_seed(0)
    actor_critic = make_actor_critic(FocalAD(TINY))
    policy = collection_policy(actor_critic)
    head = actor_critic.refinement
    ppo = PPOConfig(collector=backend, num_envs=4, num_workers=2, frames_per_batch=16, minibatch_size=8,
                    total_frames=32)  # 2 envs per worker: the [workers, envs, T] → [num_envs, T] path
    factories = env_factories("focalad/adversarial-v0", {"duration": 3.0}, 4, curriculum=None, frames_done=0,
                              total_frames=32)
    collector = make_collector(ppo, factories, policy, total_frames=32, seed=0, device=torch.device("cpu"))
    old = {k: v.clone() for k, v in head.state_dict().items()}
    try:
        batches = iter(collector)
        first = next(batches)
        assert first.shape == (4, 4), f"{backend}: batch {tuple(first.shape)}, want [num_envs, T]"
        with torch.no_grad():
            head.net[-1].bias.add_(2.0 * torch.randn_like(head.net[-1].bias))  # a large step of the head
            head.log_std.add_(0.5)
        collector.update_policy_weights_()
        second = next(batches).clone()
    finally:
        collector.shutdown()
    with torch.no_grad():
        new_log_prob = actor_critic.distribution(second).log_prob(second[CHOICE_KEY])
        head.load_state_dict(old)
        old_log_prob = actor_critic.distribution(second).log_prob(second[CHOICE_KEY])
    torch.testing.assert_close(second[LOG_PROB_KEY], new_log_prob, atol=1e-3, rtol=1e-4)
    assert (second[LOG_PROB_KEY] - old_log_prob).abs().max() > 1.0, "the update changed nothing measurable"


def test_ray_without_room_for_the_workers_is_a_config_error(ray_cluster):
    """4 one-CPU workers on a 2-CPU cluster would wait forever for actors; it fails at once instead."""
    ppo = PPOConfig(collector="ray", num_envs=4, num_workers=4, frames_per_batch=8, minibatch_size=8,
                    total_frames=8)
    factories = env_factories("focalad/adversarial-v0", {}, 4, None, 0, 8)
    with pytest.raises(ConfigError, match=r"4 workers x ppo.ray_num_cpus=1 need 4 CPUs, the Ray cluster has 2"):
        make_collector(ppo, factories, policy=None, total_frames=8, seed=0, device=torch.device("cpu"))
    assert ray_cluster.is_initialized(), "a Ray the caller started is left running"


def test_ray_missing_is_a_config_error(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a))
    ppo = PPOConfig(collector="ray", frames_per_batch=8, minibatch_size=8, total_frames=8)
    factories = env_factories("focalad/adversarial-v0", {}, 2, None, 0, 8)
    with pytest.raises(ConfigError, match=r"ppo\.collector=ray .*pip install -e \.\[distributed\]"):
        make_collector(ppo, factories, policy=None, total_frames=8, seed=0, device=torch.device("cpu"))


def test_workers_get_consecutive_envs_with_their_curriculum_slices():
    curriculum = {"start": 0.1, "end": 0.9, "ramp_fraction": 0.5}
    factories = env_factories("focalad/adversarial-v0", {"duration": 3.0}, 4, curriculum, frames_done=400,
                              total_frames=1000)
    workers = split_among_workers(factories, 2, seed=7)
    assert [w.seed for w in workers] == [7, 8]
    assert [f for w in workers for f in w.factories] == factories  # the env order of the single process
    assert all(f.config["curriculum"] == {"start": 0.1, "end": 0.9, "ramp_frames": 125, "frames_done": 100}
               for f in factories)
    with pytest.raises(ValueError, match="4 envs do not split evenly into 3 workers"):
        split_among_workers(factories, 3, seed=0)


@pytest.mark.parametrize(("override", "message"), [
    ({"num_envs": 3, "num_workers": 2}, "num_envs=3 is not a multiple of num_workers=2"),
    ({"num_envs": 2, "num_workers": 2, "frames_per_batch": 15, "minibatch_size": 5},
     "frames_per_batch=15 is not a multiple of num_workers=2"),
])
def test_uneven_worker_split_is_a_config_error(override, message):
    with pytest.raises(ConfigError, match=message):
        PPOConfig(collector="multisync", **override)
