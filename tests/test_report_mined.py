"""``focalad-rl report --set suites=[hard.json]``: the qualitative replay of a mined file's episode plays its mined
adversary draw (as the evaluation did), not a fresh draw at difficulty 0.5 from the same seed."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import pytest

from focalad_rl.evaluation.mining import SEED_RANGES, mine
from focalad_rl.evaluation.policies import ConstantVelocity
from focalad_rl.evaluation.scenario_file import scenario_file
from focalad_rl.report import qualitative
from focalad_rl.report.build import ReportConfig, build_report
from focalad_rl.report.qualitative import QualitativeConfig

CHECKPOINT = str(Path(__file__).resolve().parents[1] / "pretrained" / "focalad-highway")
SEED = SEED_RANGES["held-out"][0]


@pytest.mark.slow
def test_the_qualitative_replay_of_a_mined_episode_plays_its_draw(tmp_path, monkeypatch):
    policy = ConstantVelocity()
    result = mine(policy, ["sudden-brake"], [SEED], budget=2, duration=15.0)
    search = {"method": "random", "budget": 2, "seed_range": "held-out", "base_seeds": [SEED, SEED + 1],
              "scenarios": ["sudden-brake"], "duration": 15.0, "certify_all": False}
    data = scenario_file(policy, "constant-velocity", result, search)
    assert len(data["scenarios"]) == 1  # constant velocity hits a lead that brakes to a stop
    mined = data["scenarios"][0]["adversary"]
    hard = tmp_path / "hard.json"
    hard.write_text(json.dumps(data))

    envs = []
    real_make = gym.make

    def spy(env_id, **kwargs):
        envs.append(real_make(env_id, **kwargs))
        return envs[-1]

    monkeypatch.setattr(qualitative.gym, "make", spy)
    config = ReportConfig(suites=[str(hard)], references=["constant-velocity"], cache_dir=str(tmp_path / "c"),
                          qualitative=QualitativeConfig(gif=False, strip_frames=1, pixels_per_m=2.0))
    metrics = build_report(CHECKPOINT, CHECKPOINT, {}, None, None, tmp_path / "r", config)
    (case,) = metrics["qualitative"]  # before == after: the fallback example, the one mined episode
    assert (case["scenario"], case["seed"]) == ("sudden-brake", SEED) and case["adversary"] == mined
    assert len(envs) == 2  # before and after
    for env in envs:
        assert env.unwrapped.ground_truth.adversary_params == pytest.approx(mined)
    (record,) = metrics["closed_loop"]["policies"]["before"]["records"]
    assert case["replay_failed"] == {"before": record["failure"], "after": record["failure"]}
    assert case["replay_matches"]
    assert json.loads((tmp_path / "r" / "metrics.json").read_text())["qualitative"][0]["adversary"] == mined
