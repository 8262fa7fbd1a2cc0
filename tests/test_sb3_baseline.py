"""The SB3 PPO baseline: a tiny real run of each variant trains, saves, loads and is scored closed loop."""

from __future__ import annotations

import json

import numpy as np
import pytest

from focalad_rl.algos.sb3_baseline import (
    MODEL_FILE,
    NormalisedTrajectory,
    SB3BaselineConfig,
    normalised_to_waypoints,
    train_sb3_baseline,
)
from focalad_rl.cli import main
from focalad_rl.envs.actions import check_trajectory
from focalad_rl.evaluation.closed_loop import ClosedLoopConfig, evaluate_closed_loop
from focalad_rl.evaluation.policies import SB3Policy

TINY = {"total_steps": 64, "n_envs": 2, "n_steps": 32, "batch_size": 32, "n_epochs": 1, "duration": 4.0}


def test_normalised_action_maps_into_the_env_box():
    zero = normalised_to_waypoints(np.zeros(12)).reshape(6, 2)
    t = 0.5 * np.arange(1, 7)
    np.testing.assert_allclose(zero[:, 0], 20.0 * t, rtol=1e-6)  # straight ahead at 20 m/s
    np.testing.assert_allclose(zero[:, 1], 0.0, atol=1e-6)
    for corner in (-np.ones(12), np.ones(12), np.full(12, 7.0)):  # beyond ±1 is clipped, never refused
        check_trajectory(normalised_to_waypoints(corner))
    top = normalised_to_waypoints(np.ones(12)).reshape(6, 2)
    assert top[-1, 0] == pytest.approx(120.0) and top[-1, 1] == pytest.approx(8.0)


def test_wrapper_space_is_the_unit_box():
    import gymnasium as gym

    import focalad_rl.envs  # noqa: F401

    env = NormalisedTrajectory(gym.make("focalad/nominal-v0", config={"duration": 1.0}))
    assert env.action_space.shape == (12,) and env.action_space.low.min() == -1.0
    env.reset(seed=0)
    env.step(env.action_space.sample())


def test_trajectory_variant_trains_saves_loads_and_is_scored(tmp_path):
    config = SB3BaselineConfig(variant="trajectory", **TINY,
                               closed_loop=ClosedLoopConfig(episodes_per_scenario=1, duration=2.0))
    metrics = train_sb3_baseline(config, tmp_path)
    assert (tmp_path / MODEL_FILE).is_file()
    assert metrics["timesteps"] >= 64 and metrics["variant"] == "trajectory"
    closed = metrics["closed_loop"]["policies"]["sb3-trajectory"]
    assert closed["env_config"] == {}
    assert closed["table"]["all"]["n"] == 6
    json.dumps(metrics, allow_nan=False)
    policy = SB3Policy(tmp_path / MODEL_FILE)  # variant read from the saved Box action space
    assert policy.variant == "trajectory"


def test_discrete_variant_through_the_command(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["baseline-sb3", "--out", str(out), "--set", "variant=discrete", "--set", "evaluate=false"]
    args += [a for k, v in TINY.items() for a in ("--set", f"{k}={v}")]
    assert main(args) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["variant"] == "discrete" and "closed_loop" not in metrics
    assert (out / "config.yaml").is_file() and (out / "logs" / "progress.csv").is_file()
    policy = SB3Policy(out / MODEL_FILE)
    assert policy.variant == "discrete"
    assert policy.env_config == {"action": {"type": "DiscreteMetaAction"}}
    result = evaluate_closed_loop(policy, suites=("nominal", "cut-in"), episodes_per_scenario=1, duration=2.0)
    assert [r["scenario"] for r in result["records"]] == ["nominal", "cut-in"]
    assert "sb3 PPO (discrete)" in capsys.readouterr().out


def test_seeds_must_stay_in_the_training_range(tmp_path):
    from focalad_rl.config import ConfigError

    with pytest.raises(ConfigError, match="training range"):
        train_sb3_baseline(SB3BaselineConfig(seed=99_999, n_envs=2, total_steps=1), tmp_path)


def test_shipped_config_is_the_schema_default():
    from pathlib import Path

    from focalad_rl.config import load_config

    path = Path(__file__).resolve().parents[1] / "configs" / "sb3_baseline.yaml"
    assert load_config(SB3BaselineConfig, path) == SB3BaselineConfig()


def test_env_section_reaches_the_training_envs_and_is_validated_like_finetunes():
    from focalad_rl.algos.sb3_baseline import EnvMaker, SB3BaselineConfig
    from focalad_rl.config import ConfigError, load_config

    section = "env={reward: {collision: 30.0}, scenario_weights: {cut-in: 1.0}}"
    config = load_config(SB3BaselineConfig, overrides=[section, "variant=discrete"])
    env = EnvMaker(config.env_id, config.variant, config.difficulty, 3.0, True, dict(config.env))()
    env.reset(seed=0)
    base = env.unwrapped
    assert base.config["reward"]["collision"] == 30.0 and base.config["reward"]["offroad"] == 10.0  # overlaid
    assert base.config["action"] == {"type": "DiscreteMetaAction"}  # the variant still sets the action
    with pytest.raises(ConfigError, match=r"baseline-sb3: env: env config 'reward\.colision' is unknown"):
        SB3BaselineConfig(env={"reward": {"colision": 1.0}})
    for own in ("difficulty", "action"):
        with pytest.raises(ConfigError, match=f"env.{own} is set by the baseline-sb3 section itself"):
            SB3BaselineConfig(env={own: 0.5})
