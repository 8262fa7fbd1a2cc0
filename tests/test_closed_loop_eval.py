"""Closed-loop evaluation on real suite episodes: records, intervals, shared seeds, the adversary's bite,
a FocalAD checkpoint and the ``focalad-rl evaluate --closed-loop`` command."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from conftest import TINY

from focalad_rl.action import trajectory_space
from focalad_rl.checkpoint import save_checkpoint
from focalad_rl.cli import main
from focalad_rl.evaluation.closed_loop import (
    HELD_OUT_SEED_BASE,
    SUITES,
    compare_closed_loop,
    evaluate_closed_loop,
    held_out_seeds,
    suite_scenarios,
)
from focalad_rl.evaluation.policies import ConstantVelocity, ExpertPolicy, FocalADPolicy, policy_from_spec
from focalad_rl.evaluation.protocol import BLOCKS
from focalad_rl.metrics.episode_metrics import EpisodeRecord
from focalad_rl.model import FocalAD

RECORD_KEYS = {"scenario", "seed", "collided", "progress_m", "route_m", "mean_speed", "traffic_speed",
               "comfort_fraction", "off_road", "completed", "failure", "infractions", "episode", "ending", "reward",
               "stock_reward", "extra"}
ALL_SCENARIOS = ["nominal", "cut-in", "sudden-brake", "tailgate", "blind-spot", "merge"]


@pytest.fixture(scope="module")
def baselines():
    return compare_closed_loop([ExpertPolicy(), ConstantVelocity()], episodes_per_scenario=2, duration=4.0)


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    model = FocalAD(TINY)
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny", model.eval())


def test_records_have_every_field_and_sane_values(baselines):
    for name, result in baselines["policies"].items():
        records = result["records"]
        assert len(records) == 2 * len(ALL_SCENARIOS), name
        for r in records:
            assert set(r) == RECORD_KEYS
            EpisodeRecord.from_dict(r)  # the metrics layer accepts it as is
            assert r["route_m"] == pytest.approx(30.0 * 4.0)  # speed_limit x duration
            assert 0.0 < r["progress_m"] < 200.0  # 4 s at <= 40 m/s
            assert 0.0 <= r["comfort_fraction"] <= 1.0
            assert r["mean_speed"] > 0.0 and r["traffic_speed"] > 0.0
            assert r["completed"] == (not r["collided"] and not r["off_road"])
            assert r["failure"] == (not r["completed"])
            assert r["ending"] == ("collision" if r["collided"] else "off_road" if r["off_road"] else "time_limit")
            assert r["stock_reward"] is None and math.isfinite(r["reward"])  # the suite has no stock reward
            assert r["extra"]["steps"] >= 1
    json.dumps(baselines, allow_nan=False)  # strict JSON: metrics.json must open in a browser


def test_every_policy_plays_the_same_held_out_seeds(baselines):
    protocol = baselines["protocol"]
    assert protocol["scenarios"] == ALL_SCENARIOS
    assert protocol["seeds"]["nominal"] == [HELD_OUT_SEED_BASE, HELD_OUT_SEED_BASE + 1]
    seeds = {name: [(r["scenario"], r["seed"]) for r in result["records"]]
             for name, result in baselines["policies"].items()}
    assert seeds["expert"] == seeds["constant-velocity"]
    assert sorted(seeds["expert"]) == sorted((s, seed) for s in ALL_SCENARIOS for seed in protocol["seeds"][s])


def test_table_rates_sit_inside_their_wilson_intervals(baselines):
    for result in baselines["policies"].values():
        table = result["table"]
        assert set(table["scenarios"]) == set(ALL_SCENARIOS)
        groups = [*table["scenarios"].values(), table["adversarial"], table["all"]]
        for group in groups:
            for key in ("collision", "success"):
                entry = group[key]
                low, high = entry["ci"]
                assert low <= entry["rate"] <= high
                assert entry["n"] == group["n"]
        assert table["adversarial"]["n"] == 10 and table["all"]["n"] == 12
        assert set(table["abilities"]) == set(ALL_SCENARIOS[1:]) | {"mean"}
        # per-scenario collision rate recomputed from the records
        for name, group in table["scenarios"].items():
            hits = [r["collided"] for r in result["records"] if r["scenario"] == name]
            assert group["collision"]["rate"] == pytest.approx(np.mean(hits))


def test_constant_velocity_collides_where_the_expert_does_not():
    """The bite: at difficulty 1 the sudden brake catches a lane keeper, never the expert (scenario_bite.py)."""
    result = compare_closed_loop([ExpertPolicy(), ConstantVelocity()], suites=("sudden-brake",),
                                 episodes_per_scenario=4, difficulty=1.0, duration=6.0)
    cv = result["policies"]["constant-velocity"]["table"]["scenarios"]["sudden-brake"]["collision"]
    expert = result["policies"]["expert"]["table"]["scenarios"]["sudden-brake"]["collision"]
    assert cv["rate"] >= 0.5
    assert expert["rate"] == 0.0
    assert cv["rate"] > expert["rate"]


def test_suites_and_seed_ranges():
    assert suite_scenarios(["adversarial", "nominal"]) == [*SUITES["adversarial"], "nominal"]
    assert suite_scenarios(["cut-in", "adversarial"]) == list(SUITES["adversarial"])
    with pytest.raises(ValueError, match="unknown closed-loop suite 'highway'"):
        suite_scenarios(["highway"])
    with pytest.raises(ValueError, match="training"):
        held_out_seeds(10, seed_base=99_995)
    with pytest.raises(ValueError, match="scenario benchmark"):
        held_out_seeds(10, seed_base=899_995)
    with pytest.raises(ValueError, match="mining"):
        held_out_seeds(500_000)  # evaluation seeds never reach the adversary-mining ranges
    # the protocol blocks: inside one block's closed-loop seeds, or clear of every reserved range
    assert held_out_seeds(100, BLOCKS["validation"].closed_loop[0])[-1] == 500_099
    with pytest.raises(ValueError, match="validation mining"):
        held_out_seeds(10, seed_base=599_995)  # past the validation block into its mining bases
    with pytest.raises(ValueError, match="validation mining seeds 600000 … 649999 and the test mining"):
        held_out_seeds(10, seed_base=649_995)  # both blocks' mining bases
    with pytest.raises(ValueError, match="mining for training seeds .* and the test closed-loop"):
        held_out_seeds(10, seed_base=799_995)  # the fine-tuning pool's bases and the test block
    with pytest.raises(ValueError, match="test block's"):
        held_out_seeds(100, seed_base=BLOCKS["test"].closed_loop[0])  # only evaluate --protocol test plays it
    assert held_out_seeds(100, BLOCKS["test"].closed_loop[0], allow_test=True)[0] == 800_000
    with pytest.raises(ValueError, match="validation closed-loop"):
        held_out_seeds(200_000, seed_base=450_000)  # a free range that runs into the validation block
    assert held_out_seeds(20, seed_base=400_000)[0] == 400_000  # free: fine-tuning's in-training validation
    with pytest.raises(ValueError, match="unique"):
        compare_closed_loop([ExpertPolicy(), ExpertPolicy()], episodes_per_scenario=1)


def test_focalad_checkpoint_acts_with_its_argmax_plan_mode(tiny_checkpoint):
    import gymnasium as gym

    import focalad_rl.envs  # noqa: F401
    from focalad_rl import scene as S

    policy = FocalADPolicy(tiny_checkpoint)
    env = gym.make("focalad/nominal-v0", config={"duration": 2.0})
    obs, _ = env.reset(seed=HELD_OUT_SEED_BASE)
    action = policy.act(obs)
    assert action.shape == (12,) and action.dtype == np.float32
    with torch.no_grad():
        out = policy.model(S.scene_from_observation(obs).unsqueeze(0))
    best = int(out["plan_logits"][0].argmax())  # a pretrained checkpoint has no refinement head: the argmax mode
    box = trajectory_space()
    mode = np.clip(out["plan_traj"][0, best].reshape(-1).numpy(), box.low, box.high)
    np.testing.assert_allclose(action, mode, rtol=0, atol=1e-6)
    env.step(action)  # the env accepts it


def test_focalad_checkpoint_runs_through_the_evaluator(tiny_checkpoint):
    result = evaluate_closed_loop(FocalADPolicy(tiny_checkpoint, name="tiny"), episodes_per_scenario=1,
                                  duration=2.0)
    assert result["policy"] == "tiny"
    assert [r["scenario"] for r in result["records"]] == ALL_SCENARIOS
    assert result["table"]["all"]["n"] == 6
    assert all(math.isfinite(r["progress_m"]) for r in result["records"])


def test_workers_give_the_same_records_as_one_process():
    one = evaluate_closed_loop(ExpertPolicy(), suites=("nominal",), episodes_per_scenario=2, duration=2.0)
    two = evaluate_closed_loop(ExpertPolicy(), suites=("nominal",), episodes_per_scenario=2, duration=2.0,
                               workers=2)
    strip = [{k: v for k, v in r.items() if k != "extra"} for r in one["records"]]
    assert strip == [{k: v for k, v in r.items() if k != "extra"} for r in two["records"]]


def test_policy_from_spec(tiny_checkpoint, tmp_path):
    assert policy_from_spec("expert").env_config == {"ego_driver": "expert"}
    assert policy_from_spec("constant-velocity").name == "constant-velocity"
    assert isinstance(policy_from_spec(str(tiny_checkpoint)), FocalADPolicy)
    with pytest.raises(ValueError, match="not one of"):
        policy_from_spec(str(tmp_path / "nothing"))
    labelled = policy_from_spec(f"ppo-s1={tiny_checkpoint}")
    assert isinstance(labelled, FocalADPolicy) and labelled.name == "ppo-s1"
    assert policy_from_spec("rule=expert").name == "rule"
    with pytest.raises(ValueError, match="not one of"):
        policy_from_spec(f"x={tmp_path / 'nothing'}")


def test_evaluate_command_writes_closed_loop_metrics(tiny_checkpoint, tmp_path, capsys):
    out = tmp_path / "eval"
    code = main(["evaluate", "--checkpoint", str(tiny_checkpoint), "--closed-loop", "nominal", "sudden-brake",
                 "--episodes", "1", "--baselines", "expert", "--set", "closed_loop.duration=2", "--out", str(out)])
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    closed = metrics["closed_loop"]
    assert set(closed["policies"]) == {"tiny", "expert"}
    assert closed["protocol"]["scenarios"] == ["nominal", "sudden-brake"]
    assert "open_loop" not in metrics
    printed = capsys.readouterr().out
    assert "## tiny closed loop" in printed and "Collision (%) [95% CI]" in printed
    assert main(["evaluate", "--checkpoint", str(tiny_checkpoint), "--closed-loop", "highway",
                 "--out", str(tmp_path / "bad")]) == 2
    assert main(["evaluate", "--checkpoint", str(tmp_path / "missing"), "--closed-loop", "nominal",
                 "--out", str(tmp_path / "bad")]) == 2
    assert "checkpoint config not found" in capsys.readouterr().err
