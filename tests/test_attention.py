"""Where ELAI looks: slot → vehicle identification on seeded scenes, α share and top-k membership on a tiny
random-init model, and ``focalad-rl attention`` end to end."""

from __future__ import annotations

import json
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import TINY

import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids)
from focalad_rl import scene as S
from focalad_rl.checkpoint import save_checkpoint
from focalad_rl.cli import main
from focalad_rl.episode_log import LANE, X
from focalad_rl.evaluation.attention import (
    NO_SLOT,
    decision_record,
    decision_targets,
    plan_target_lane,
    slot_of,
)
from focalad_rl.evaluation.policies import FocalADPolicy
from focalad_rl.metrics.attention import attention_summary, slot_attention
from focalad_rl.model import FocalAD

ADVERSARIAL = ("cut-in", "sudden-brake", "tailgate", "blind-spot", "merge")


def _reset(scenario: str, seed: int):
    env = gym.make(S.env_id(scenario), config={"difficulty": 1.0})
    obs, info = env.reset(seed=seed)
    return env, obs, info


def _lane_change_plan(obs, side: int) -> np.ndarray:
    """[12] a plan at the current speed that ends one lane to the left (side = +1) or right (-1)."""
    speed = float(obs["ego_status"][0])
    t = np.arange(1, 7) * S.POLICY_DT
    return np.stack([speed * t, side * 4.0 * t / t[-1]], axis=-1).reshape(-1).astype(np.float32)


@pytest.mark.parametrize("scenario", ADVERSARIAL)
def test_the_adversary_slot_holds_the_adversary(scenario):
    env, obs, info = _reset(scenario, 500_000)
    base = env.unwrapped
    slot = slot_of(info["agent_ids"], base.ground_truth.adversary_id)
    assert slot != NO_SLOT, "the adversary starts near the ego: it must be among the nearest agents"
    expected, _ = S.world_to_ego(base.adversary.position[None], base.adversary.heading, base.vehicle.position,
                                 base.vehicle.heading)
    positions = obs["agents"][:, -1, 0:2]
    assert np.allclose(positions[slot], expected[0], atol=1e-3)
    others = np.delete(np.arange(len(positions)), slot)
    assert not np.any(np.all(np.isclose(positions[others], expected[0], atol=1e-3), axis=-1))
    targets = decision_targets(obs, info, _lane_change_plan(obs, 0), env, range_m=1000.0)
    assert targets["adversary_slot"] == slot and not targets["lane_change"]
    assert targets["adversary_distance_m"] == pytest.approx(float(np.hypot(*expected[0])), abs=1e-3)
    near = decision_targets(obs, info, _lane_change_plan(obs, 0), env, range_m=0.5 * targets["adversary_distance_m"])
    assert near["adversary_slot"] == NO_SLOT  # out of range: not measured


def test_slot_of_an_absent_vehicle_is_no_slot():
    ids = np.array([4, 7, 2, -1])
    assert slot_of(ids, 7) == 1
    assert slot_of(ids, 9) == NO_SLOT
    assert slot_of(ids, -1) == NO_SLOT  # an empty slot is never "the vehicle -1"


def test_the_rear_car_is_the_nearest_behind_in_the_target_lane():
    """Against the ground-truth log: the nearest vehicle behind the ego whose logged lane is the target lane."""
    checked = 0
    for seed in range(500_000, 500_020):
        env, obs, info = _reset("nominal", seed)
        base = env.unwrapped
        lane = base.vehicle.lane_index
        for side in (1, -1):  # ego-frame y left: the lane to the left has the smaller index
            plan = _lane_change_plan(obs, side)
            target = plan_target_lane(base, plan)
            if target is None or target[2] != lane[2] - side:
                assert target in (None, lane)  # off the road side: no lane there
                continue
            targets = decision_targets(obs, info, plan, env, range_m=1000.0)
            assert targets["lane_change"]
            snap = base.ground_truth.snapshots[-1]
            ego_x = snap.states[0, X]
            behind = [(snap.states[r, X], int(snap.ids[r])) for r in range(1, len(snap.ids))
                      if int(snap.states[r, LANE]) == target[2] and snap.states[r, X] < ego_x]
            if not behind:
                assert targets["rear_id"] == NO_SLOT
                continue
            assert targets["rear_id"] == max(behind)[1]
            slot = targets["rear_slot"]
            if slot != NO_SLOT:
                assert info["agent_ids"][slot] == targets["rear_id"]
                assert obs["agents"][slot, -1, 0] < 0  # behind the ego
                assert abs(obs["agents"][slot, -1, 1] - side * 4.0) < 2.5  # in the lane on that side
                checked += 1
        env.close()
    assert checked >= 3, "the seeds should give a few followers in the scene to check"


def test_alpha_share_is_one_for_the_only_pick_and_zero_off_the_topk():
    torch.manual_seed(0)
    policy = FocalADPolicy.from_modules(FocalAD(TINY).eval(), None, "tiny")
    _, obs, _ = _reset("cut-in", 500_001)
    present = np.flatnonzero(obs["agents_valid"][:, -1])
    assert len(present) > TINY.top_k, "the scene needs more agents than the top-k to leave one out"
    policy.act(obs)
    out = policy.last_output
    index, valid, alpha = (out[k][0].numpy() for k in ("topk_index", "topk_valid", "alpha"))
    outside = [int(s) for s in present if s not in index[valid]]
    share, hit = slot_attention(index, valid, alpha, outside[0])
    assert (share, hit) == (0.0, False)
    share, hit = slot_attention(index, valid, alpha, int(index[0]))
    assert hit and 0.0 < share < 1.0

    alone = {k: v.copy() for k, v in obs.items()}
    keep = int(present[0])
    alone["agents_valid"][np.arange(len(alone["agents_valid"])) != keep] = 0  # the only agent in the scene
    policy.act(alone)
    out = policy.last_output
    targets = {"adversary_slot": keep, "rear_slot": NO_SLOT}
    record = decision_record(targets, out, elai=True)
    assert record["adversary_alpha"] == pytest.approx(1.0) and record["adversary_in_topk"]
    assert record["topk_size"] == 1 and record["rear_alpha"] is None
    assert decision_record({"adversary_slot": int(present[1]), "rear_slot": NO_SLOT}, out, elai=True)[
        "adversary_alpha"] == 0.0  # absent from the scene, so absent from the top-k


def test_summary_means_and_intervals():
    s = attention_summary([1.0, 0.0, 0.5, 0.5], [True, False, True, True], [0.2] * 4, ["a", "a", "b", "b"])
    assert s["decisions"] == 4 and s["episodes"] == 2
    assert s["alpha_share"] == pytest.approx(0.5) and s["topk_recall"] == pytest.approx(0.75)
    low, high = s["alpha_share_ci"]
    assert low <= 0.5 <= high  # episode means are 0.5 and 0.5: every resample gives 0.5
    assert low == pytest.approx(0.5) and high == pytest.approx(0.5)
    low, high = s["topk_recall_ci"]
    assert 0.0 < low < 0.75 < high <= 1.0
    assert attention_summary([], [], [], [])["alpha_share"] is None
    with pytest.raises(ValueError, match="one entry per decision"):
        attention_summary([1.0], [True, False], [0.2], ["a"])


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    root = tmp_path_factory.mktemp("ckpt")
    torch.manual_seed(0)
    elai = save_checkpoint(root / "tiny", FocalAD(TINY).eval())
    plain = save_checkpoint(root / "tiny-no-elai", FocalAD(replace(TINY, use_elai=False)).eval())
    return elai, plain


def test_command_runs_end_to_end_on_one_episode_per_scenario(checkpoints, tmp_path, capsys):
    elai, plain = checkpoints
    out = tmp_path / "run"
    assert main(["attention", "--checkpoint", str(elai), str(plain), "--episodes", "1", "--set",
                 "closed_loop.duration=3", "--set", "closed_loop.difficulty=1.0", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["checkpoints"]) == {"tiny", "tiny-no-elai"}
    for name, result in metrics["checkpoints"].items():
        assert result["elai"] == (name == "tiny")
        assert set(result["summary"]) == {*ADVERSARIAL, "pooled"}
        assert len(result["decisions"]) == sum(e["steps"] for e in result["episodes"]) > 0
        pooled = result["summary"]["pooled"]
        assert pooled["decisions"] == len(result["decisions"])
        assert pooled["adversary"]["decisions"] == sum(d["adversary_slot"] != NO_SLOT for d in result["decisions"])
        assert pooled["adversary"]["decisions"] > 0, "the adversaries start within 40 m"
        assert pooled["rear_in_scene"] <= pooled["rear_on_road"] <= pooled["lane_change_decisions"]
        share = pooled["adversary"]["alpha_share"]
        if result["elai"]:
            assert 0.0 <= share <= 1.0
        else:
            assert share is None and pooled["adversary"]["topk_recall"] is None
    assert metrics["checkpoints"]["tiny"]["decisions"][0]["seed"] == 500_000
    table = (out / "attention.md").read_text()
    assert "| tiny-no-elai | pooled |" in table and "no ELAI" in table
    assert "| tiny | cut-in |" in capsys.readouterr().out


def test_command_refuses_bad_input_in_one_line(checkpoints, tmp_path, capsys):
    elai, _ = checkpoints
    assert main(["attention", "--checkpoint", str(elai), "--closed-loop", "no-such-suite",
                 "--out", str(tmp_path / "a")]) == 2
    assert "unknown closed-loop suite 'no-such-suite'" in capsys.readouterr().err
    assert main(["attention", "--checkpoint", str(tmp_path / "none"), "--out", str(tmp_path / "b")]) == 2
    assert capsys.readouterr().err.count("\n") == 1
