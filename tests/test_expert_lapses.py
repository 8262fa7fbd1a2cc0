"""Expert lapses (DART-style perturbations): off by default without touching the episode, logged when on, held
exactly by the ego while they last, and the samples whose ego future overlaps one are left out of the data."""

import gymnasium as gym
import numpy as np
import pytest

import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids)
from focalad_rl import scene as S
from focalad_rl.data.rollout import EpisodeJob, run_expert_episode
from focalad_rl.data.samples import _future_in_lapse, episode_samples
from focalad_rl.envs.ground_truth import ACCELERATION
from focalad_rl.envs.simple_plans import null_action


def _expert_run(seed: int, steps: int, **config):
    env = gym.make("focalad/nominal-v0", config={"ego_driver": "expert", "duration": 30.0, **config})
    obs, _ = env.reset(seed=seed)
    observations = [obs]
    for _ in range(steps):
        obs, *_ = env.step(null_action())
        observations.append(obs)
    return env.unwrapped, observations


def test_lapses_off_by_default_leave_the_episode_unchanged():
    default_env, default_obs = _expert_run(3, 8)
    off_env, off_obs = _expert_run(3, 8, expert_lapses={"rate": 0.0})
    assert default_env.ground_truth.lapses == off_env.ground_truth.lapses == []
    for a, b in zip(default_obs, off_obs):
        np.testing.assert_array_equal(a["agents"], b["agents"])
        np.testing.assert_array_equal(a["ego_hist"], b["ego_hist"])


def test_a_lapse_holds_its_acceleration_and_is_logged():
    env, _ = _expert_run(5, 24, expert_lapses={"rate": 2.0, "min_acceleration": 1.0, "max_acceleration": 2.0})
    lapses = env.ground_truth.lapses
    assert lapses, "rate 2/s over 12 s must start at least one lapse"
    first = lapses[0]
    assert 1.0 <= first["acceleration"] <= 2.0
    assert 1.5 - 1e-9 <= first["end"] - first["start"] <= 5.0 + 1e-9
    # every snapshot strictly inside the lapse shows the ego applying exactly the lapse's acceleration
    inside = [s for s in env.ground_truth.snapshots if first["start"] < s.time <= first["end"] - 1e-9]
    assert inside
    for snap in inside:
        assert snap.states[0, ACCELERATION] == pytest.approx(first["acceleration"])


def test_lapse_bounds_are_checked():
    with pytest.raises(ValueError, match="expert_lapses.min_duration"):
        gym.make("focalad/nominal-v0", config={"expert_lapses": {"min_duration": 3.0, "max_duration": 2.0}})
    with pytest.raises(ValueError, match="expert_lapses.rate"):
        gym.make("focalad/nominal-v0", config={"expert_lapses": {"rate": -1.0}})


def test_future_overlap_rule():
    lapse = [{"start": 4.0, "end": 6.0, "acceleration": 1.0}]
    assert not _future_in_lapse(0.5, lapse)  # future (0.5, 3.5] ends before the lapse
    assert _future_in_lapse(1.5, lapse)  # (1.5, 4.5] reaches into it
    assert _future_in_lapse(5.0, lapse)  # decided during the lapse
    assert not _future_in_lapse(6.0, lapse)  # decided as it ends: the future is the expert's recovery


def test_samples_overlapping_a_lapse_are_dropped():
    job = EpisodeJob(split="nominal-train", episode=0, seed=11, scenario="nominal", difficulty=0.5,
                     duration=12.0, steps=13, expert_lapse_rate=0.3)
    observations, slot_ids, log, summary = run_expert_episode(job)
    assert summary["lapses"] == log.lapses and log.lapses
    samples = episode_samples(observations, slot_ids, log, steps=job.steps, scenario=0, seed=job.seed, episode=0)
    expected = [k for k in range(min(job.steps, len(observations)))
                if not _future_in_lapse(k * S.POLICY_DT, log.lapses)]
    assert samples["meta/step"].tolist() == expected
    assert len(expected) < min(job.steps, len(observations))
    assert samples["ego_future"].shape == (len(expected), S.PLAN_STEPS, 3)
