"""SB3 agents trained in highway-env's own envs (algos/sb3_stock.py) and played there natively
(focalad_rl/evaluation/stock_agent.py): the safe export acts as SB3 does, the native episode is measured into the
same records, and a native agent is refused where it cannot play."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3 import DQN, PPO

from focalad_rl.algos.sb3_stock import StockAgentConfig, train_stock_agent
from focalad_rl.cli import main
from focalad_rl.config import ConfigError, load_config
from focalad_rl.envs.stock import make_native, native_id
from focalad_rl.evaluation.closed_loop import EpisodeJob, compare_closed_loop, play_episode
from focalad_rl.evaluation.policies import ConstantVelocity, policy_from_spec
from focalad_rl.evaluation.stock_agent import SPEC_FILE, WEIGHTS_FILE, StockAgentPolicy
from focalad_rl.metrics.episode_metrics import count_lane_changes

ROOT = Path(__file__).resolve().parents[1]
TINY = {"dqn": ["total_steps=60", "dqn.learning_starts=20", "dqn.buffer_size=100", "dqn.net_arch=[16, 16]"],
        "ppo": ["total_steps=32", "ppo.n_envs=2", "ppo.n_steps=16", "ppo.batch_size=16", "ppo.n_epochs=1",
                "ppo.net_arch=[16, 16]"]}


@pytest.fixture(scope="module", params=["dqn", "ppo"])
def trained(request, tmp_path_factory):
    """(algo, run directory) of a tiny agent trained through the command."""
    algo = request.param
    out = tmp_path_factory.mktemp(algo) / "run"
    args = ["baseline-stock", "--config", str(ROOT / f"configs/stock_{algo}.yaml"), "--out", str(out)]
    assert main(args + [a for kv in TINY[algo] for a in ("--set", kv)]) == 0
    return algo, out


def test_the_safe_export_acts_as_sb3_predicts(trained):
    algo, out = trained
    model = (DQN if algo == "dqn" else PPO).load(out / "model.zip")  # our own file: unpickling it is fine here
    policy = policy_from_spec(str(out))
    assert isinstance(policy, StockAgentPolicy) and policy.name == f"sb3-{algo}-stock"
    observations = np.random.default_rng(0).uniform(-1, 1, size=(64, 5, 5)).astype(np.float32)
    actions = [policy.act(o) for o in observations]
    assert actions == [int(model.predict(o, deterministic=True)[0]) for o in observations]
    assert len(set(actions)) > 1 or algo == "dqn", "a constant policy makes the comparison weak"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["timesteps"] >= 32 and metrics["env_id"] == "highway-fast-v0"
    spec = json.loads((out / SPEC_FILE).read_text())
    assert spec["env_config"] == {"observation": {"type": "Kinematics"}, "action": {"type": "DiscreteMetaAction"}}


def test_a_native_episode_is_measured_like_ours(trained):
    _, out = trained
    policy = StockAgentPolicy(out)
    record = play_episode(policy, EpisodeJob(0, "stock-highway-fast", 800_000, 0, 0.5, 6.0))
    assert record.extra["native"] == "highway-fast-v0" and record.reward is None
    assert record.ending in ("collision", "time_limit")
    assert record.failure == (record.ending == "collision") and record.collided == (record.ending == "collision")
    if record.ending == "time_limit":
        assert record.extra["steps"] == 6 and record.extra["time_s"] == pytest.approx(6.0)  # 1 Hz decisions
    assert record.progress_m > 0 and record.mean_speed > 0 and record.stock_reward is not None
    assert record.route_m == pytest.approx(30.0 * 6.0)
    again = play_episode(policy, EpisodeJob(0, "stock-highway-fast", 800_000, 0, 0.5, 6.0))
    assert again.progress_m == record.progress_m and again.stock_reward == record.stock_reward


def test_merge_v0_gets_the_protocols_time_limit(trained):
    _, out = trained
    policy = StockAgentPolicy(out)
    record = play_episode(policy, EpisodeJob(0, "stock-merge", 800_001, 0, 0.5, 3.0))
    assert record.extra["time_s"] <= 3.0 + 1e-9
    assert record.ending in ("collision", "time_limit", "end_of_road")


def test_a_native_agent_is_refused_on_our_suite_and_with_an_env_section(trained):
    _, out = trained
    policy = StockAgentPolicy(out)
    with pytest.raises(ValueError, match="highway-env's own envs only.*nominal"):
        compare_closed_loop([policy, ConstantVelocity()], suites=("nominal",), episodes_per_scenario=1)
    with pytest.raises(ValueError, match="an env section"):
        compare_closed_loop([policy], suites=("stock:highway-fast-v0",), episodes_per_scenario=1,
                            env={"reward": {"collision": 5.0}})


def test_a_tampered_export_is_refused_in_one_line(trained, tmp_path):
    _, out = trained
    for name in (SPEC_FILE, WEIGHTS_FILE):
        (tmp_path / name).write_bytes((out / name).read_bytes())
    spec = json.loads((tmp_path / SPEC_FILE).read_text())
    spec["widths"] = [8, 16]
    (tmp_path / SPEC_FILE).write_text(json.dumps(spec))
    with pytest.raises(ValueError, match=r"layers\.0\.weight") as err:
        StockAgentPolicy(tmp_path).act(np.zeros((5, 5), np.float32))
    assert "\n" not in str(err.value)
    spec["activation"] = "os.system"
    (tmp_path / SPEC_FILE).write_text(json.dumps(spec))
    with pytest.raises(ValueError, match="activation"):
        StockAgentPolicy(tmp_path)


def test_the_fast_layer_changes_no_step_of_a_native_env():
    fast, stock = make_native("merge-v0"), make_native("merge-v0", fast_simulation=False)
    obs_f, _ = fast.reset(seed=3)
    obs_s, _ = stock.reset(seed=3)
    assert type(fast.unwrapped.road).__name__ == "FastRoad" and type(stock.unwrapped.road).__name__ == "Road"
    assert np.array_equal(obs_f, obs_s)
    for action in [3, 3, 0, 1, 2, 4, 1, 1]:
        step_f, step_s = fast.step(action), stock.step(action)
        assert np.array_equal(step_f[0], step_s[0]) and step_f[1:4] == step_s[1:4]


def test_names_configs_and_lane_changes():
    assert native_id("stock-highway") == "highway-v0" and native_id("stock-merge") == "merge-v0"
    with pytest.raises(ValueError, match="'nominal' is not one of highway-env's own envs"):
        native_id("nominal")
    with pytest.raises(ValueError, match="unknown stock highway-env id 'racetrack-v0'"):
        make_native("racetrack-v0")
    for algo in ("dqn", "ppo"):
        assert load_config(StockAgentConfig, ROOT / f"configs/stock_{algo}.yaml") == StockAgentConfig(algo=algo)
    with pytest.raises(ConfigError, match="training range"):
        StockAgentConfig(algo="ppo", seed=99_998)
    assert count_lane_changes([0, 0, 1, 1, 2, 1]) == 3 and count_lane_changes([2]) == 0


def test_training_seeds_reach_the_envs(tmp_path):
    config = load_config(StockAgentConfig, ROOT / "configs/stock_dqn.yaml", TINY["dqn"] + ["seed=7"])
    metrics = train_stock_agent(config, tmp_path)
    assert metrics["config"]["seed"] == 7 and metrics["timesteps"] == 60
