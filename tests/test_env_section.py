"""The ``env:`` section of evaluate, mine, collect and dagger (issue #16 item 3): as finetune's, its keys reach
every env the command builds (worker processes included), and unknown keys and the keys the command sets itself
are refused in one line naming them. That an empty section changes nothing was checked by running the commands
before and after the change (records, shards and scenario files compared byte for byte; see the commit)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from focalad_rl.algos.dagger import OWN_ENV_KEYS as DAGGER_KEYS
from focalad_rl.algos.dagger import DaggerConfig, RelabelJob, relabel_episode
from focalad_rl.cli import main
from focalad_rl.commands import demo
from focalad_rl.commands.mine import MineConfig
from focalad_rl.config import ConfigError, load_config
from focalad_rl.data import load_manifest, open_split
from focalad_rl.data.collect import plan_jobs
from focalad_rl.data.config import OWN_ENV_KEYS as COLLECT_KEYS
from focalad_rl.data.config import CollectConfig, sample_steps
from focalad_rl.data.rollout import env_config
from focalad_rl.evaluation import closed_loop
from focalad_rl.evaluation.checkpoint_scoring import EvaluateConfig
from focalad_rl.evaluation.closed_loop import OWN_ENV_KEYS as CLOSED_LOOP_KEYS
from focalad_rl.evaluation.closed_loop import compare_closed_loop
from focalad_rl.evaluation.mining import SEED_RANGES, mine
from focalad_rl.evaluation.policies import ConstantVelocity
from focalad_rl.evaluation.scenario_file import ScenarioFileError, load_scenario_file
from focalad_rl.report.build import ReportConfig

CHECKPOINT = str(Path(__file__).resolve().parents[1] / "pretrained" / "focalad-highway")
SEED = SEED_RANGES["held-out"][0]
SCHEMAS = {"evaluate": (EvaluateConfig, CLOSED_LOOP_KEYS), "mine": (MineConfig, CLOSED_LOOP_KEYS),
           "collect": (CollectConfig, COLLECT_KEYS), "dagger": (DaggerConfig, DAGGER_KEYS),
           "report": (ReportConfig, CLOSED_LOOP_KEYS), "demo": (demo.DemoConfig, demo.OWN_ENV_KEYS)}


@pytest.mark.parametrize("command", SCHEMAS)
def test_env_section_is_checked_by_the_env_layer_and_refuses_the_commands_own_keys(command):
    schema, own = SCHEMAS[command]
    config = load_config(schema, overrides=["env={reward: {collision: 50.0}, speed_limit: 25.0}"])
    assert config.env == {"reward": {"collision": 50.0}, "speed_limit": 25.0}
    assert schema().env == {}
    with pytest.raises(ConfigError, match=rf"^{command}: env: env config 'reward\.colision' is unknown") as err:
        schema(env={"reward": {"colision": 50.0}})
    assert "\n" not in str(err.value)
    with pytest.raises(ConfigError, match=rf"^{command}: env: env config 'speed_limt' is unknown"):
        schema(env={"speed_limt": 25.0})
    with pytest.raises(ConfigError, match="'reward.collision' = -1.0 is out of range"):
        schema(env={"reward": {"collision": -1.0}})
    assert {"difficulty", "duration"} & set(own)
    for key in own:
        with pytest.raises(ConfigError, match=rf"^{command}: env\.{key} is set by the {command} section itself"):
            schema(env={key: 0.5})


@pytest.mark.parametrize("argv", [
    ["evaluate", "--checkpoint", CHECKPOINT, "--closed-loop", "nominal"],
    ["mine", "--policy", "constant-velocity", "--base-seeds", f"{SEED}:{SEED + 1}"],
    ["collect"],
    ["dagger", "--set", f"init={CHECKPOINT}"],
])
@pytest.mark.parametrize(("env", "named"), [("{duration: 3.0}", "env.duration"),
                                            ("{reward: {colision: 5.0}}", "reward.colision")])
def test_the_cli_refuses_a_bad_env_key_in_one_line_naming_it(argv, env, named, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # mine's run directory goes under the working directory
    assert main([*argv, "--out", str(tmp_path / "out"), "--set", f"env={env}"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and named in err and argv[0] in err
    assert not (tmp_path / "out").exists() and not (tmp_path / "runs").exists()  # refused before any run


def test_evaluate_env_reaches_the_closed_loop_envs_in_worker_processes(tmp_path, capsys):
    """route_m = speed_limit x duration is measured from the env's own config in each (spawned) worker."""
    out = tmp_path / "eval"
    assert main(["evaluate", "--checkpoint", CHECKPOINT, "--closed-loop", "sudden-brake", "--episodes", "2",
                 "--baselines", "constant-velocity", "--workers", "2", "--set", "closed_loop.duration=2",
                 "--set", "env={speed_limit: 20.0, reward: {collision: 50.0}}", "--out", str(out)]) == 0
    closed = json.loads((out / "metrics.json").read_text())["closed_loop"]
    assert closed["protocol"]["env"] == {"speed_limit": 20.0, "reward": {"collision": 50.0}}
    records = [r for p in closed["policies"].values() for r in p["records"]]
    assert len(records) == 4 and all(r["route_m"] == 40.0 for r in records)
    assert 'env {"speed_limit": 20.0' in capsys.readouterr().out
    # in this process: the cached env was built with the section over the protocol's keys
    result = compare_closed_loop([ConstantVelocity()], ["sudden-brake"], 1, duration=2.0,
                                 env={"reward": {"collision": 50.0}, "lanes_count": 3})
    built = [env.unwrapped.config for (scenario, key), env in closed_loop._ENVS.items()
             if scenario == "sudden-brake" and '"lanes_count": 3' in key]
    assert built and built[0]["reward"]["collision"] == 50.0 and built[0]["lanes_count"] == 3
    assert built[0]["duration"] == 2.0 and built[0]["difficulty"] == 0.5
    assert result["policies"]["constant-velocity"]["records"][0]["route_m"] == 60.0  # default speed limit 30
    assert "env" not in compare_closed_loop([ConstantVelocity()], ["nominal"], 1, duration=1.0)["protocol"]
    with pytest.raises(ValueError, match="env.adversary is set by the closed loop section itself"):
        compare_closed_loop([ConstantVelocity()], ["nominal"], 1, env={"adversary": {}})


def test_mine_env_reaches_both_drivers_is_recorded_and_replayed(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    hard = tmp_path / "hard.json"
    assert main(["mine", "--policy", "constant-velocity", "--scenarios", "sudden-brake", "--base-seeds",
                 f"{SEED}:{SEED + 1}", "--budget", "1", "--out", str(hard), "--name", "t",
                 "--set", "env={speed_limit: 25.0}"]) == 0
    data = load_scenario_file(hard)
    assert data["search"]["env"] == {"speed_limit": 25.0}
    assert len(data["scenarios"]) == 1  # constant velocity still hits the lead that brakes to a stop
    built = [env.unwrapped.config for (scenario, key), env in closed_loop._ENVS.items()
             if scenario == "sudden-brake" and '"speed_limit": 25.0' in key]
    assert {c["ego_driver"] for c in built} == {"policy"} and len(built) >= 1
    # a replay plays the file's env, overlaid by evaluate's own env section
    out = tmp_path / "replay"
    assert main(["evaluate", "--checkpoint", CHECKPOINT, "--closed-loop", str(hard), "--baselines",
                 "constant-velocity", "--set", "env={ego_speed: 20.0}", "--out", str(out)]) == 0
    closed = json.loads((out / "metrics.json").read_text())["closed_loop"]
    assert closed["protocol"]["env"] == {"speed_limit": 25.0, "ego_speed": 20.0}
    records = [r for p in closed["policies"].values() for r in p["records"]]
    assert len(records) == 2 and all(r["route_m"] == 25.0 * 15.0 for r in records)
    capsys.readouterr()
    # without an env section the file stays as before, and a bad search.env is refused in one line
    plain = mine(ConstantVelocity(), ["sudden-brake"], [SEED], budget=1, duration=3.0)
    assert plain["bases"][0]["draws"]
    broken = dict(data, search={**data["search"], "env": {"difficulty": 0.2}})
    path = tmp_path / "broken.json"
    path.write_text(json.dumps(broken))
    with pytest.raises(ScenarioFileError, match=r"'search\.env': mine: env\.difficulty is set by the mine"):
        load_scenario_file(path)


def _first_plan_length(samples) -> float:
    """x (forward, ego frame) of the ego 3 s after the first decision, m."""
    return float(samples["ego_future"][0, -1, 0])


def test_collect_env_reaches_the_expert_episodes_in_worker_processes(tmp_path):
    base = ["collect", "--set", "nominal_train.episodes=0", "--set", "nominal_val.episodes=2",
            "--set", "adversarial_val.episodes=0", "--set", "episode_duration=8", "--set", "progress=false"]
    assert main([*base, "--set", "workers=1", "--out", str(tmp_path / "plain")]) == 0
    assert main([*base, "--set", "workers=2", "--set", "env={ego_speed: 12.0, reward: {collision: 50.0}}",
                 "--out", str(tmp_path / "slow")]) == 0
    plain, slow = (open_split(tmp_path / name, "nominal-val") for name in ("plain", "slow"))
    for split in (plain, slow):
        assert len(split) > 0
    # the expert starts (and cruises) at the env's ego_speed: 3 s of its future cover much less road
    plain_x = _first_plan_length(plain[np.arange(1)])
    slow_x = _first_plan_length(slow[np.arange(1)])
    assert plain_x > 60.0 and 25.0 < slow_x < 45.0
    manifest = load_manifest(tmp_path / "slow")
    assert manifest["env_config"] == {"ego_driver": "expert", "duration": 8.0, "ego_speed": 12.0,
                                      "reward": {"collision": 50.0}}
    assert load_manifest(tmp_path / "plain")["env_config"] == {"ego_driver": "expert", "duration": 8.0}
    assert all("env" not in episode for episode in manifest["splits"]["nominal-val"]["episodes"])
    # own keys first, the section after; the lapse rate stays the split's own key
    config = CollectConfig(env={"lanes_count": 3})
    config.nominal_train.expert_lapse_rate = 0.5
    job = plan_jobs(config)[0]
    assert env_config(job) == {"ego_driver": "expert", "duration": 21.0, "difficulty": 0.5,
                               "expert_lapses": {"rate": 0.5}, "lanes_count": 3}


def test_dagger_env_reaches_the_rollout_env():
    steps = sample_steps(8.0)
    plain, _ = relabel_episode(RelabelJob(CHECKPOINT, 50_000, 0, 8.0, steps))
    slow, summary = relabel_episode(RelabelJob(CHECKPOINT, 50_000, 0, 8.0, steps, {"ego_speed": 12.0}))
    # the expert's label from the first decision: 3 s at the env's (lower) ego_speed
    assert _first_plan_length(plain) > 50.0 and 25.0 < _first_plan_length(slow) < 40.0
    assert summary["decisions"] > 0
    config = load_config(DaggerConfig, overrides=["env={ego_speed: 12.0}"])
    assert config.env == {"ego_speed": 12.0}
