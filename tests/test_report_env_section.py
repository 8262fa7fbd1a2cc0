"""The ``env:`` section of report and demo (issue #16 item 3), as evaluate's: checked by the env layer when the
config loads (unknown keys, bad values and the keys the command sets itself fail in one line), merged into every
env the command builds (the report's closed-loop episodes, a mined file's replay and the qualitative replays; the
demo's collection, fine-tuning and report), part of the report's cache key and recorded as protocol.env when not
empty. That ``env: {}`` changes nothing was checked by running the report before and after the change (metrics.json
equal but for wall times, figures byte-identical, cached evaluations still hit; see the commit)."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import pytest

from focalad_rl.algos.finetune import OWN_ENV_KEYS as FINETUNE_KEYS
from focalad_rl.cli import main
from focalad_rl.commands import demo
from focalad_rl.data.config import OWN_ENV_KEYS as COLLECT_KEYS
from focalad_rl.evaluation.closed_loop import OWN_ENV_KEYS as CLOSED_LOOP_KEYS
from focalad_rl.evaluation.closed_loop import ClosedLoopConfig
from focalad_rl.evaluation.mining import SEED_RANGES
from focalad_rl.report import qualitative
from focalad_rl.report.build import ReportConfig, build_report
from focalad_rl.report.cache import EvaluationCache
from focalad_rl.report.qualitative import QualitativeConfig
from focalad_rl.report.results import PolicySpec, closed_loop_results

CHECKPOINT = str(Path(__file__).resolve().parents[1] / "pretrained" / "focalad-highway")


def test_the_demo_refuses_every_key_one_of_its_stages_sets():
    assert set(demo.OWN_ENV_KEYS) == set(COLLECT_KEYS) | set(FINETUNE_KEYS) | set(CLOSED_LOOP_KEYS)


@pytest.mark.parametrize("argv", [["report", "--before", CHECKPOINT, "--after", CHECKPOINT], ["demo", "--quick"]])
@pytest.mark.parametrize(("env", "named"), [("{duration: 3.0}", "env.duration"),
                                            ("{reward: {colision: 5.0}}", "reward.colision")])
def test_the_cli_refuses_a_bad_env_key_in_one_line_naming_it(argv, env, named, tmp_path, capsys):
    assert main([*argv, "--out", str(tmp_path / "out"), "--set", f"env={env}"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and named in err and argv[0] in err
    assert not (tmp_path / "out").exists()  # refused before any run directory


def test_report_env_reaches_the_closed_loop_and_the_replays_and_keys_the_cache(tmp_path, monkeypatch):
    """route_m = speed_limit x duration is measured from each episode's env; the replay's gym.make sees it too."""
    made = []
    real_make = gym.make

    def spy(env_id, **kwargs):
        made.append(dict(kwargs.get("config", {})))
        return real_make(env_id, **kwargs)

    monkeypatch.setattr(qualitative.gym, "make", spy)
    config = ReportConfig(suites=["sudden-brake"], references=["constant-velocity"], cache_dir=str(tmp_path / "c"),
                          closed_loop=ClosedLoopConfig(episodes_per_scenario=1, duration=2.0),
                          qualitative=QualitativeConfig(gif=False, strip_frames=1),
                          env={"speed_limit": 20.0, "reward": {"collision": 50.0}})
    metrics = build_report(CHECKPOINT, CHECKPOINT, {}, None, None, tmp_path / "r", config)
    closed = metrics["closed_loop"]
    assert closed["protocol"]["env"] == {"speed_limit": 20.0, "reward": {"collision": 50.0}}
    records = [r for p in closed["policies"].values() for r in p["records"]]
    assert len(records) == 3 and all(r["route_m"] == 40.0 for r in records)
    assert metrics["qualitative"] and made  # the fallback example was replayed, under the section
    assert all(c["speed_limit"] == 20.0 and c["reward"] == {"collision": 50.0} and c["duration"] == 2.0
               for c in made)
    assert 'env {"reward": {"collision": 50.0}, "speed_limit": 20.0}' in (tmp_path / "r" / "report.md").read_text()
    # the section is part of the cache key: the same report without it evaluates afresh, and records no env
    config.env = {}
    plain = build_report(CHECKPOINT, CHECKPOINT, {}, None, None, tmp_path / "p", config)
    assert plain["cache"]["misses"] == {"closed_loop": 3} and "env" not in plain["closed_loop"]["protocol"]
    assert all(r["route_m"] == 60.0 for p in plain["closed_loop"]["policies"].values() for r in p["records"])
    again = build_report(CHECKPOINT, CHECKPOINT, {}, None, None, tmp_path / "q", config)
    assert again["cache"]["hits"] == {"closed_loop": 3}


def test_report_env_reaches_a_mined_files_replay(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # mine's run directory goes under the working directory
    seed = SEED_RANGES["held-out"][0]
    hard = tmp_path / "hard.json"
    assert main(["mine", "--policy", "constant-velocity", "--scenarios", "sudden-brake", "--base-seeds",
                 f"{seed}:{seed + 1}", "--budget", "1", "--out", str(hard), "--name", "t"]) == 0
    capsys.readouterr()
    specs = [PolicySpec.from_source("cv", "reference", "constant-velocity")]
    cache = EvaluationCache(tmp_path / "c")
    result = closed_loop_results(specs, [str(hard)], ClosedLoopConfig(), cache, env={"speed_limit": 25.0})
    assert result["protocol"]["env"] == {"speed_limit": 25.0}
    assert all(r["route_m"] == 25.0 * result["protocol"]["duration"] for r in result["policies"]["cv"]["records"])
    plain = closed_loop_results(specs, [str(hard)], ClosedLoopConfig(), cache)
    assert cache.summary()["misses"] == {"closed_loop": 2} and "env" not in plain["protocol"]


def test_demo_env_goes_to_every_stage(tmp_path, monkeypatch):
    seen = {}
    monkeypatch.setattr(demo, "collect", lambda config, root: seen.setdefault("collect", config))
    monkeypatch.setattr(demo, "finetune", lambda config, run_dir, init: seen.setdefault("finetune", config))
    monkeypatch.setattr(demo, "build_report", lambda *args: seen.setdefault("report", args[6]) and {})
    for env in ({}, {"speed_limit": 25.0, "reward": {"collision": 50.0}}):
        seen.clear()
        config = demo.DemoConfig(env=env)
        budget = config.budgets.quick
        demo.collect_data(config, budget, tmp_path / "data")
        finetuned = demo.finetune_briefly(config, budget, tmp_path / "data", tmp_path / f"ft{len(env)}")
        demo.write_report(config, budget, tmp_path / "data", finetuned, {}, tmp_path / "report")
        assert {stage: c.env for stage, c in seen.items()} == dict.fromkeys(("collect", "finetune", "report"), env)
        json.dumps([c.env for c in seen.values()])  # plain data, as saved in each stage's config
