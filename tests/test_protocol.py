"""The protocol blocks: disjoint seed ranges, the test block played only through ``--protocol test`` with enough
episodes, and the test log each such run appends (who, when, which commit, what was played, where it went)."""

from __future__ import annotations

import datetime
import itertools
import json
import subprocess
from pathlib import Path

import pytest
import torch
from conftest import TINY

from focalad_rl.checkpoint import save_checkpoint
from focalad_rl.cli import main
from focalad_rl.commands import evaluate as evaluate_command
from focalad_rl.data.shards import sha256_file
from focalad_rl.evaluation.escape_rule import DEFAULT_CHECKPOINT
from focalad_rl.evaluation.mining import SEED_RANGES
from focalad_rl.evaluation.protocol import (
    BLOCKS,
    RESERVED_SEEDS,
    TEST_MIN_EPISODES,
    append_test_log,
    check_mining_seeds,
    git_state,
    log_entry,
)
from focalad_rl.model import FocalAD


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    model = FocalAD(TINY)
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny", model.eval())


def test_every_reserved_range_is_disjoint_and_the_blocks_sit_where_documented():
    for (a, (low_a, high_a)), (b, (low_b, high_b)) in itertools.combinations(RESERVED_SEEDS.items(), 2):
        assert high_a <= low_b or high_b <= low_a, (a, b)
    assert BLOCKS["validation"].closed_loop == (500_000, 600_000)
    assert BLOCKS["validation"].mining == (600_000, 650_000) and BLOCKS["test"].mining == (650_000, 700_000)
    low, high = BLOCKS["test"].closed_loop
    assert high - low >= 10 * TEST_MIN_EPISODES
    held_out = SEED_RANGES["held-out"]  # mining's evaluation range is the two blocks' bases together
    assert (BLOCKS["validation"].mining[0], BLOCKS["test"].mining[1]) == held_out
    check_mining_seeds("test", [650_000, 650_009])
    with pytest.raises(ValueError, match="outside the test block's mining bases 650000:700000"):
        check_mining_seeds("test", [600_000, 600_009])
    with pytest.raises(ValueError, match="not one of validation, test"):
        check_mining_seeds("holdout", [600_000])


def test_protocol_test_refuses_fewer_than_the_floor(tiny_checkpoint, tmp_path, capsys):
    log = tmp_path / "log.jsonl"
    code = main(["evaluate", "--checkpoint", str(tiny_checkpoint), "--closed-loop", "nominal", "--episodes",
                 str(TEST_MIN_EPISODES - 1), "--protocol", "test", "--test-log", str(log),
                 "--out", str(tmp_path / "small")])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert f"--protocol test needs --episodes >= {TEST_MIN_EPISODES} per scenario, got {TEST_MIN_EPISODES - 1}" \
        in err and "\n" not in err
    assert not log.exists() and not (tmp_path / "small" / "metrics.json").exists()
    # without --protocol test the test block's seeds are refused too
    assert main(["evaluate", "--checkpoint", str(tiny_checkpoint), "--closed-loop", "nominal", "--episodes", "1",
                 "--set", f"closed_loop.seed_base={BLOCKS['test'].closed_loop[0]}",
                 "--out", str(tmp_path / "sneak")]) == 2
    assert "only `focalad-rl evaluate --protocol test` plays them" in capsys.readouterr().err


def test_protocol_validation_plays_the_validation_block(tiny_checkpoint, tmp_path):
    out = tmp_path / "val"
    assert main(["evaluate", "--checkpoint", str(tiny_checkpoint), "--closed-loop", "nominal", "--episodes", "2",
                 "--protocol", "validation", "--set", "closed_loop.seed_base=400000", "--set",
                 "closed_loop.duration=2", "--test-log", str(tmp_path / "log.jsonl"), "--out", str(out)]) == 0
    protocol = json.loads((out / "metrics.json").read_text())["closed_loop"]["protocol"]
    assert protocol["seeds"]["nominal"] == [500_000, 500_001] and protocol["block"] == "validation"
    assert not (tmp_path / "log.jsonl").exists()  # only the test block is logged


def test_protocol_test_appends_one_log_line_per_run(tiny_checkpoint, tmp_path, monkeypatch):
    monkeypatch.setattr(evaluate_command, "TEST_MIN_EPISODES", 1)  # the floor itself is tested above
    log = tmp_path / "results" / "test_log.jsonl"
    before = datetime.datetime.now(datetime.UTC).replace(microsecond=0)
    for run in ("a", "b"):
        assert main(["evaluate", "--checkpoint", str(tiny_checkpoint), "--closed-loop", "nominal", "--episodes",
                     "1", "--baselines", "constant-velocity", "escape-rule", "--protocol", "test", "--test-log", str(log),
                     "--set", "closed_loop.duration=2", "--out", str(tmp_path / run)]) == 0
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    assert len(lines) == 2
    entry = lines[1]
    assert set(entry) == {"utc", "commit", "dirty", "command", "policies", "suites", "difficulty",
                          "episodes_per_scenario", "seeds", "output"}
    assert before <= datetime.datetime.fromisoformat(entry["utc"]) <= datetime.datetime.now(datetime.UTC)
    assert entry["policies"] == [
        {"spec": f"--checkpoint {tiny_checkpoint}", "name": "tiny",
         "weights_sha256": sha256_file(tiny_checkpoint / "model.safetensors")},
        {"spec": "--baselines constant-velocity", "name": "constant-velocity", "weights_sha256": None},
        {"spec": "--baselines escape-rule", "name": "escape-rule",  # the rule drives this checkpoint's plan
         "weights_sha256": sha256_file(Path(DEFAULT_CHECKPOINT) / "model.safetensors")}]
    assert entry["command"] == "evaluate" and entry["suites"] == ["nominal"]
    assert entry["difficulty"] == 0.5 and entry["episodes_per_scenario"] == 1
    assert entry["seeds"] == [800_000, 800_001] and entry["output"] == str(tmp_path / "b" / "metrics.json")
    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    assert entry["commit"] == head and isinstance(entry["dirty"], bool)
    played = json.loads((tmp_path / "b" / "metrics.json").read_text())["closed_loop"]["protocol"]
    assert played["seeds"]["nominal"] == [800_000] and played["block"] == "test"


def test_log_writer_outside_a_checkout(tmp_path):
    assert git_state(tmp_path) == {"commit": None, "dirty": None}
    who = [{"spec": "--policy escape-rule", "name": "escape-rule", "weights_sha256": "ab" * 32}]
    entry = log_entry("mine", who, ["cut-in"], None, 3, tmp_path / "hard.json", [650_000, 650_002],
                           root=tmp_path)
    path = append_test_log(tmp_path / "new" / "log.jsonl", entry)
    append_test_log(path, entry)
    lines = path.read_text().splitlines()
    assert len(lines) == 2 and json.loads(lines[0]) == {**entry, "output": str(tmp_path / "hard.json")}
    assert json.loads(lines[0])["seeds"] == [650_000, 650_003]


def test_the_log_names_the_commit_a_run_started_on(tiny_checkpoint, tmp_path, monkeypatch):
    """A long test run can end after the checkout moved on: the line keeps the state read when it started."""
    monkeypatch.setattr(evaluate_command, "TEST_MIN_EPISODES", 1)
    states = iter([{"commit": "start", "dirty": False}, {"commit": "later", "dirty": True}])
    monkeypatch.setattr(evaluate_command, "git_state", lambda *a, **k: next(states))
    log = tmp_path / "log.jsonl"
    assert main(["evaluate", "--checkpoint", str(tiny_checkpoint), "--closed-loop", "nominal", "--episodes", "1",
                 "--protocol", "test", "--test-log", str(log), "--set", "closed_loop.duration=1",
                 "--out", str(tmp_path / "run")]) == 0
    entry = json.loads(log.read_text())
    assert (entry["commit"], entry["dirty"]) == ("start", False)


def test_mine_keeps_the_test_bases_for_protocol_test(tmp_path, capsys):
    log = tmp_path / "log.jsonl"
    base = ["mine", "--policy", "constant-velocity", "--scenarios", "sudden-brake", "--budget", "1", "--set",
            "duration=2", "--test-log", str(log)]
    assert main([*base, "--base-seeds", "650000:650001", "--out", str(tmp_path / "a.json")]) == 2
    assert "mine them with --protocol test" in capsys.readouterr().err
    assert main([*base, "--protocol", "test", "--base-seeds", "600000:600001", "--out", str(tmp_path / "b.json")]) == 2
    assert "outside the test block's mining bases" in capsys.readouterr().err
    assert main([*base, "--out", str(tmp_path / "c.json")]) == 2
    assert "--base-seeds A:B or --protocol" in capsys.readouterr().err
    assert main([*base, "--protocol", "test", "--base-seeds", "650000:650001", "--out", str(tmp_path / "d.json")]) == 0
    entry = json.loads(log.read_text())
    assert entry["command"] == "mine" and entry["seeds"] == [650_000, 650_001]
    assert entry["output"] == str(tmp_path / "d.json") and entry["suites"] == ["sudden-brake"]
    assert json.loads((tmp_path / "d.json").read_text())["search"]["base_seeds"] == [650_000, 650_001]


def test_git_state_dirty_means_tracked_code_changed(tmp_path):
    def git(*args):
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)
    git("init", "-q")
    log = tmp_path / "docs" / "results" / "test_log.jsonl"
    log.parent.mkdir(parents=True)
    log.write_text("")
    (tmp_path / "policy.py").write_text("x = 1\n")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "init")
    assert git_state(tmp_path)["dirty"] is False
    log.write_text('{"run": 1}\n')  # a logged run appends to the log: not a change of what ran
    (tmp_path / "results.json").write_text("{}")  # nor is an untracked result file
    assert git_state(tmp_path)["dirty"] is False
    (tmp_path / "policy.py").write_text("x = 2\n")
    assert git_state(tmp_path)["dirty"] is True
