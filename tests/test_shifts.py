"""Shifted conditions (envs/shifts.py): each shift really changes its env and nothing it should not, the suite
words parse and fail in one line, and a closed-loop comparison keeps every shift's episodes apart on the same
seeds with a per-policy summary of failure against the unshifted failure."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import TINY

import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids)
from focalad_rl.checkpoint import save_checkpoint
from focalad_rl.cli import main
from focalad_rl.config import ConfigError
from focalad_rl.envs.config import check_env_section
from focalad_rl.envs.observation import build_scene
from focalad_rl.envs.registry import ADVERSARIAL
from focalad_rl.envs.road import MAIN_EDGE
from focalad_rl.envs.shifts import SHIFTS, check_shift_env, shifted_env, split_shifts
from focalad_rl.episode_log import SPEED
from focalad_rl.evaluation.closed_loop import OWN_ENV_KEYS, compare_closed_loop, suite_scenarios
from focalad_rl.evaluation.policies import ExpertPolicy, IDMPlannerPolicy
from focalad_rl.metrics.degradation import shift_degradation
from focalad_rl.metrics.episode_metrics import EpisodeRecord
from focalad_rl.metrics.table import format_shift_table
from focalad_rl.model import FocalAD
from focalad_rl.report.build import ReportConfig
from focalad_rl.scene import env_id

SEED = 500_000


def _reset(scenario: str, shift: str = "", **config):
    env = gym.make(env_id(scenario), config={"ego_driver": "expert", "duration": 2.0, **shifted_env(config, shift)})
    obs, _ = env.reset(seed=SEED)
    return env.unwrapped, obs


def _background(base) -> int:
    return sum(getattr(v, "role", "background") == "background" for v in base.road.vehicles)


@pytest.mark.parametrize("name", list(SHIFTS))
def test_every_shift_is_a_valid_env_section_with_a_doc(name):
    check_env_section(dict(SHIFTS[name].env), OWN_ENV_KEYS, "closed loop")
    assert SHIFTS[name].doc and not set(SHIFTS[name].env) & set(OWN_ENV_KEYS)


@pytest.mark.parametrize(("shift", "lanes"), [("", 4), ("lanes3", 3), ("lanes5", 5)])
def test_lanes_shifts_build_that_many_lanes_and_every_adversary_still_sets_up(shift, lanes):
    for scenario in ADVERSARIAL:
        base, obs = _reset(scenario, shift)
        assert len(base.road.network.graph[MAIN_EDGE[0]][MAIN_EDGE[1]]) == lanes
        assert base.adversary is not None and not base.vehicle.crashed
        # every lane the road has is in the observed map (merge's ramp too: 5 lanes + ramp fill the 6 slots)
        assert int(obs["map_valid"].any(axis=1).sum()) == lanes + (scenario == "merge")


def test_dense_shift_fills_the_window_with_more_traffic():
    assert _background(_reset("nominal")[0]) == 12
    assert _background(_reset("nominal", "dense")[0]) >= 18  # 24 asked; the window holds about 20


@pytest.mark.parametrize(("shift", "speed"), [("speed20", 20.0), ("speed32", 32.0)])
def test_speed_shifts_start_the_ego_and_its_adversary_at_that_speed(shift, speed):
    for scenario in ("sudden-brake", "cut-in"):
        base, obs = _reset(scenario, shift)
        first = base.ground_truth.snapshots[0]  # the warm-up's first frame
        assert first.states[0, SPEED] == speed
        row = list(first.ids).index(base.adversary.agent_id)
        assert first.states[row, SPEED] == speed
        # the warm-up's traffic slows every ego a little; the shifted one still decides faster or slower
        unshifted = float(_reset(scenario)[1]["ego_status"][0])
        assert (float(obs["ego_status"][0]) - unshifted) * (speed - 25.0) > 0


def test_noise_shift_corrupts_the_observation_and_leaves_the_simulator_alone():
    clean, clean_obs = _reset("cut-in")
    noisy, noisy_obs = _reset("cut-in", "noise")
    assert noisy.config["detection_noise"]["enabled"] and not clean.config["detection_noise"]["enabled"]
    for a, b in zip(clean.ground_truth.snapshots, noisy.ground_truth.snapshots, strict=True):  # the same traffic
        assert np.array_equal(a.ids, b.ids) and np.array_equal(a.states, b.states)
    truth, _ = build_scene(noisy.ground_truth.snapshots, noisy.road, noisy.vehicle)  # what it would observe clean
    assert np.array_equal(truth["agents"], clean_obs["agents"])
    both = truth["agents_valid"].astype(bool) & noisy_obs["agents_valid"].astype(bool)
    error = np.abs(noisy_obs["agents"][..., :2] - truth["agents"][..., :2])[both]
    assert error.size and 0.05 < error.mean() < 1.0  # jitter of 0.3 m std: mean |error| ≈ 0.24 m


def test_suite_words_parse_and_bad_ones_fail_in_one_line():
    assert suite_scenarios(["shift"], allow_shifts=True) == list(ADVERSARIAL)
    assert suite_scenarios(["nominal", "shift:dense"], allow_shifts=True) == ["nominal"]
    assert split_shifts(["shift:speed32", "nominal", "shift:noise", "shift:noise"]) == (["nominal"],
                                                                                       ["noise", "speed32"])
    assert split_shifts(["shift", "shift:noise"])[1] == list(SHIFTS)
    with pytest.raises(ValueError, match=r"^unknown shift 'fog' in 'shift:fog' \(known: noise, dense, lanes3, "
                                         r"lanes5, speed20, speed32; or 'shift' for all of them\)$"):
        suite_scenarios(["shift:fog"], allow_shifts=True)
    with pytest.raises(ValueError, match="'shift:noise': shifted conditions are played by `focalad-rl evaluate"):
        suite_scenarios(["adversarial", "shift:noise"])  # mine, attention, report: refused, not ignored
    with pytest.raises(ValueError, match="'stock:highway-v0' cannot be played under 'shift'"):
        suite_scenarios(["stock:highway-v0", "shift"], allow_shifts=True)
    with pytest.raises(ValueError, match="env.lanes_count is what shift 'lanes3' changes"):
        check_shift_env({"lanes_count": 3}, ["noise", "lanes3"])
    with pytest.raises(ValueError, match="env.detection_noise.enabled is what shift 'noise' changes"):
        check_shift_env({"detection_noise": {"enabled": False}}, ["noise"])
    check_shift_env({"detection_noise": {"position_std": 1.0}, "lanes_count": 3}, ["noise", "dense"])  # tunes it
    assert shifted_env({"detection_noise": {"position_std": 1.0}}, "noise")["detection_noise"] == {
        "position_std": 1.0, "enabled": True}


def _record(seed: int, failed: bool) -> EpisodeRecord:
    return EpisodeRecord("cut-in", seed, collided=failed, progress_m=1.0, route_m=1.0, mean_speed=1.0,
                         traffic_speed=1.0, comfort_fraction=1.0, completed=not failed)


def test_degradation_counts_pairs_and_reads_ratios_like_the_increase_factor():
    before = [_record(s, f) for s, f in enumerate([True, False, False, False])]
    after = [_record(s, f) for s, f in enumerate([False, True, True, False])]
    d = shift_degradation(before, after)
    assert d["n"] == 4 and d["failure"]["events"] == 2 and d["unshifted_failure"]["events"] == 1
    assert d["ratio"] == 2.0 and d["difference"] == 0.25 and d["pairs"] == {"worse": 2, "better": 1}
    low, high = d["failure"]["ci"]
    assert low < 0.5 < high
    only_shifted = shift_degradation(after[-1:] + [_record(9, False)], [after[-1], _record(9, True)])
    assert only_shifted["ratio"] is None and only_shifted["failure"]["events"] == 1  # inf, as JSON stores it
    table = format_shift_table({"p": {"dense": d, "noise": only_shifted}})
    assert "| p | dense | 4 | 50.0 [" in table and "| 2.00x | 25.0 | 2 / 1 |" in table and "| inf |" in table
    with pytest.raises(ValueError, match="not the same episodes"):
        shift_degradation(before, after[:3])


def test_a_shifted_comparison_keeps_each_shift_apart_on_the_same_seeds():
    policies = [ExpertPolicy(), IDMPlannerPolicy()]
    result = compare_closed_loop(policies, ["shift:noise"], episodes_per_scenario=1, duration=2.0)
    plain = compare_closed_loop(policies, ["adversarial"], episodes_per_scenario=1, duration=2.0)
    assert result["protocol"]["shifts"] == {"noise": {"env": {"detection_noise": {"enabled": True}},
                                                      "doc": SHIFTS["noise"].doc}}
    assert result["protocol"]["scenarios"] == list(ADVERSARIAL)

    def played(records):
        return [{k: v for k, v in r.items() if k != "extra"} for r in records]

    for name in ("expert", "idm-planner"):
        entry, shifted = result["policies"][name], result["policies"][name]["shifts"]["noise"]
        assert played(entry["records"]) == played(plain["policies"][name]["records"])  # the same reference
        assert [(r["scenario"], r["seed"]) for r in shifted["records"]] == \
            [(r["scenario"], r["seed"]) for r in entry["records"]]
        assert all(r["extra"]["shift"] == "noise" for r in shifted["records"])
        assert all("shift" not in r["extra"] for r in entry["records"])
        for r in shifted["records"]:  # failure = collision ∪ off-road ∪ any ending but the time limit
            assert r["failure"] == (r["collided"] or r["off_road"] or not r["completed"])
        assert set(shifted["table"]["scenarios"]) == set(ADVERSARIAL)
        summary = result["shift_summary"][name]["noise"]
        assert summary["n"] == len(ADVERSARIAL)
        assert summary["failure"]["events"] == shifted["table"]["adversarial"]["failure"]["events"]
    # the privileged expert reads the simulator, which the noise leaves alone; the IDM planner reads the noise
    expert = result["policies"]["expert"]
    assert played(expert["shifts"]["noise"]["records"]) == played(expert["records"])
    idm = result["policies"]["idm-planner"]
    assert played(idm["shifts"]["noise"]["records"]) != played(idm["records"])
    json.dumps(result, allow_nan=False)


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny", FocalAD(TINY).eval())


def test_evaluate_plays_a_shift_with_the_protocol_and_baselines(tiny_checkpoint, tmp_path, capsys):
    out = tmp_path / "eval"
    assert main(["evaluate", "--checkpoint", str(tiny_checkpoint), "--closed-loop", "sudden-brake", "shift:lanes3",
                 "--episodes", "1", "--protocol", "validation", "--baselines", "constant-velocity",
                 "--set", "closed_loop.duration=2", "--out", str(out)]) == 0
    closed = json.loads((out / "metrics.json").read_text())["closed_loop"]
    assert closed["protocol"]["block"] == "validation" and closed["protocol"]["seeds"] == {"sudden-brake": [SEED]}
    assert set(closed["shift_summary"]) == {"tiny", "constant-velocity"}
    assert set(closed["shift_summary"]["tiny"]) == {"lanes3"}
    assert list(closed["policies"]["tiny"]["shifts"]["lanes3"]["table"]["scenarios"]) == ["sudden-brake"]
    printed = capsys.readouterr().out
    assert "## tiny under shift lanes3" in printed and "| tiny | lanes3 | 1 |" in printed
    assert "| constant-velocity | lanes3 | 1 |" in printed


@pytest.mark.parametrize(("argv", "message"), [
    (["--closed-loop", "shift:fog"], "unknown shift 'fog' in 'shift:fog' (known: noise, dense"),
    (["--closed-loop", "hard.json", "shift"], "a scenario file is replayed as it was mined, not under 'shift'"),
    (["--closed-loop", "shift:lanes3", "--set", "env={lanes_count: 3}"], "env.lanes_count is what shift 'lanes3'"),
])
def test_evaluate_refuses_a_bad_shift_in_one_line(argv, message, tiny_checkpoint, tmp_path, capsys):
    assert main(["evaluate", "--checkpoint", str(tiny_checkpoint), *argv, "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


def test_mine_and_report_refuse_a_shift_instead_of_ignoring_it(tmp_path, capsys):
    assert main(["mine", "--policy", "constant-velocity", "--scenarios", "shift", "--out", str(tmp_path)]) == 2
    assert "shifted conditions are played by `focalad-rl evaluate" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="report: suites: closed-loop suite 'shift:dense': shifted conditions"):
        ReportConfig(suites=["nominal", "shift:dense"])
