"""Online adversary pools: the mixture replays pool entries exactly, keeps its nominal share, refuses bad pool
files in one line, and a tiny fine-tune refreshes its pool against the current policy."""

from __future__ import annotations

import json
import multiprocessing as mp

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import TINY

import focalad_rl.envs  # noqa: F401  (registers the ids)
from focalad_rl.algos.adversary_pool import AdversaryPool, PoolConfig
from focalad_rl.checkpoint import save_checkpoint
from focalad_rl.cli import main
from focalad_rl.envs.pool_reader import FORMAT, VERSION, PoolReader
from focalad_rl.envs.simple_plans import constant_velocity_plan
from focalad_rl.evaluation.mining import SEED_RANGES, candidate_params
from focalad_rl.model import FocalAD

SEED = SEED_RANGES["training"][0]


def _pool_file(path, entries):
    path.write_text(json.dumps({"format": FORMAT, "version": VERSION, "entries": entries}))
    return str(path)


def test_a_pool_episode_replays_the_mined_episode_and_nominal_share_is_kept(tmp_path):
    entry = {"scenario": "cut-in", "seed": SEED + 1, "adversary": candidate_params("cut-in", SEED + 1, 0)}
    pool = _pool_file(tmp_path / "pool.json", [entry])
    env = gym.make("focalad/adversarial-v0", config={"adversarial_probability": 0.9, "duration": 3.0,
                                                      "adversary_pool": {"file": pool, "share": 0.5}})
    alone = gym.make("focalad/cut-in-v0", config={"adversary": entry["adversary"], "duration": 3.0})
    expected, expected_info = alone.reset(seed=entry["seed"])
    kinds = []
    for k in range(300):
        obs, info = env.reset(seed=11) if k == 0 else env.reset()
        pooled = env.unwrapped._forced is not None
        kinds.append("pool" if pooled else info["scenario"])
        if pooled and kinds.count("pool") == 1:  # the first pool episode: step it beside the scenario's own env
            assert info["adversary"] == expected_info["adversary"]
            mine, theirs = obs, expected
            for _ in range(4):
                assert all(np.array_equal(mine[key], theirs[key]) for key in mine)
                mine = env.step(constant_velocity_plan(mine))[0]
                theirs = alone.step(constant_velocity_plan(theirs))[0]
    n = len(kinds)
    # p = 0.9 adversarial, half of it from the pool: 45 % pool, 45 % drawn adversaries, 10 % nominal
    assert 0.36 * n < kinds.count("pool") < 0.54 * n
    assert 0.05 * n < kinds.count("nominal") < 0.16 * n


def test_without_a_pool_file_the_mixture_plays_as_before(tmp_path):
    plain = gym.make("focalad/adversarial-v0", config={"duration": 2.0})
    empty = gym.make("focalad/adversarial-v0", config={"duration": 2.0, "adversary_pool": {
        "file": str(tmp_path / "not-yet.json"), "share": 0.5}})
    for k in range(6):
        a, ia = plain.reset(seed=5) if k == 0 else plain.reset()
        b, ib = empty.reset(seed=5) if k == 0 else empty.reset()
        assert ia["scenario"] == ib["scenario"] and np.array_equal(a["agents"], b["agents"])


@pytest.mark.parametrize(("content", "expect"), [
    ("{not json", "not a JSON adversary pool"),
    (json.dumps({"format": "x", "version": 1, "entries": []}), "not an adversary pool"),
    (json.dumps({"format": FORMAT, "version": VERSION, "entries": [{"scenario": "nominal"}]}),
     "'entries[0].scenario' = \"nominal\""),
    (json.dumps({"format": FORMAT, "version": VERSION, "entries": [
        {"scenario": "merge", "seed": 1, "adversary": {**candidate_params("merge", 1, 0), "time_gap": 50.0}}]}),
     "'entries[0].adversary.time_gap' = 50.0 is out of range"),
])
def test_bad_pool_files_get_one_line(tmp_path, content, expect):
    path = tmp_path / "pool.json"
    path.write_text(content)
    with pytest.raises(ValueError) as err:
        PoolReader(str(path)).current()
    assert "\n" not in str(err.value) and str(path) in str(err.value) and expect in str(err.value)
    with pytest.raises(ValueError, match="adversary_pool.share"):
        gym.make("focalad/adversarial-v0", config={"adversary_pool": {"file": str(path), "share": 1.5}})


@pytest.mark.parametrize("background", [False, True])
def test_tiny_finetune_refreshes_its_pool_against_the_current_policy(tmp_path, background):
    torch.manual_seed(0)
    init = save_checkpoint(tmp_path / "pretrained", FocalAD(TINY), meta={"command": "test"})
    run = tmp_path / "ft"
    # 8 s episodes: long enough for the lead to brake, so the untrained planner's failures are found
    args = ["finetune", "--init", str(init), "--out", str(run), "--set", "duration=8.0",
            "--set", "ppo.frames_per_batch=16", "--set", "ppo.minibatch_size=8", "--set", "ppo.num_envs=2",
            "--set", "ppo.critic_warmup_iters=1", "--set", "ppo.eval_episodes=1", "--set", "progress=false",
            "--set", "threads=1", "--set", "ppo.total_frames=32", "--set", "pool.enabled=true",
            "--set", "pool.refresh_every=1", "--set", "pool.base_seeds=1", "--set", "pool.budget=1",
            "--set", "pool.scenarios=[sudden-brake]", "--set", f"pool.background={str(background).lower()}"]
    assert main(args) == 0
    history = json.loads((run / "metrics.json").read_text())["history"]
    assert len(history) == 2 and all("pool_size" in h and "pool_refresh_s" in h for h in history)
    pool = json.loads((run / "pool" / "pool.json").read_text())
    assert pool["refresh"] == 2 and pool["iteration"] == 2  # one before training, one after each iteration
    seeds = [e["seed"] for e in pool["entries"]]
    # a background refresh lands after the batch it was due at is logged: the file can be one refresh ahead
    logged = history[-1]["pool_size"]
    assert (len(seeds) >= logged if background else len(seeds) == logged) and logged >= 1
    assert set(seeds) <= {SEED, SEED + 1, SEED + 2}
    for entry in pool["entries"]:  # each a certified failure of the snapshot it was mined against
        assert entry["scenario"] == "sudden-brake"
    assert (run / "pool" / "policy-2" / "model.safetensors").is_file()
    if background:  # the refreshes after each batch mined in a spawned process: training waited only to snapshot
        assert all(h["pool_blocking_s"] < h["pool_refresh_s"] for h in history[1:])


def test_closing_the_pool_ends_a_refresh_in_flight(tmp_path):
    """A stopped run (SIGINT/SIGTERM) closes its pool: the background miner is ended, not waited for."""
    torch.manual_seed(0)
    config = PoolConfig(enabled=True, background=True, base_seeds=8, budget=64, scenarios=["sudden-brake"])
    pool = AdversaryPool(config, tmp_path / "pool", duration=15.0, env_id="focalad/adversarial-v0")
    before = set(mp.active_children())
    pool.refresh_in_background(FocalAD(TINY), iteration=0, meta={"command": "test"})
    workers = [w for w in mp.active_children() if w not in before]
    assert workers and all(w.is_alive() for w in workers)  # 8 bases x 64 draws of 15 s: minutes of mining left
    pool.close()
    assert not any(w.is_alive() for w in workers) and pool.poll() is None
