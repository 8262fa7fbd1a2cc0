"""Adversary mining on real suite episodes: it finds constant velocity's failures, keeps only certified draws,
replays them identically, reports the attack success rate with Wilson intervals, and refuses bad files in one
line."""

from __future__ import annotations

import copy
import itertools
import json

import pytest

from focalad_rl.cli import main
from focalad_rl.envs.adversaries import PARAMS
from focalad_rl.evaluation import closed_loop
from focalad_rl.evaluation.closed_loop import RESERVED_SEEDS, held_out_seeds
from focalad_rl.evaluation.mining import (
    SEED_RANGES,
    MineJob,
    attack_success_table,
    candidate_params,
    mine,
    mine_base,
    parse_seed_range,
)
from focalad_rl.evaluation.policies import ConstantVelocity, LookaheadExpertPolicy
from focalad_rl.evaluation.scenario_file import ScenarioFileError, load_scenario_file, replay, scenario_file
from focalad_rl.metrics.intervals import wilson_interval

SEED = SEED_RANGES["held-out"][0]
DURATION = 15.0  # s: the protocol's episode length, so every trigger time falls inside it


@pytest.fixture(scope="module")
def mined_cv():
    """Constant velocity mined on 2 base seeds of sudden-brake and cut-in, budget 2."""
    policy = ConstantVelocity()
    result = mine(policy, ["sudden-brake", "cut-in"], [SEED, SEED + 1], budget=2, duration=DURATION)
    search = {"method": "random", "budget": 2, "seed_range": "held-out", "base_seeds": [SEED, SEED + 2],
              "scenarios": ["sudden-brake", "cut-in"], "duration": DURATION, "certify_all": False}
    return result, scenario_file(policy, "constant-velocity", result, search)


def test_candidates_are_reproducible_inside_the_ranges_and_differ_per_draw():
    for scenario, specs in PARAMS.items():
        a, b = candidate_params(scenario, SEED, 0), candidate_params(scenario, SEED, 1)
        assert a == candidate_params(scenario, SEED, 0)
        assert a != b and set(a) == set(specs)
        for name, value in {**a, **b}.items():
            low, high = specs[name].bounds
            assert low <= value <= high


def test_mining_finds_constant_velocitys_failure_of_sudden_brake_and_certifies_it(mined_cv):
    result, data = mined_cv
    braking = [b for b in result["bases"] if b["scenario"] == "sudden-brake"]
    assert all(b["found"] for b in braking)  # a lane keeper at constant speed hits a lead that brakes to a stop
    for base in result["bases"]:
        for draw in base["draws"]:
            if draw["kept"]:
                assert draw["policy"]["failure"] and draw["policy"]["collided"]
                assert draw["certificate"] is not None and not draw["certificate"]["failure"]
        assert base["found"] == any(d["kept"] for d in base["draws"])
        assert len(base["draws"]) <= 2 and (not base["found"] or base["draws"][-1]["kept"])  # stops at the first
    asr = result["asr"]
    assert asr["sudden-brake"]["found"] == 2 and asr["sudden-brake"]["n"] == 2
    assert asr["pooled"]["n"] == 4
    assert asr["pooled"]["ci95"] == pytest.approx(list(wilson_interval(asr["pooled"]["found"], 4)))
    assert len(data["scenarios"]) == asr["pooled"]["found"]


def test_a_certified_draw_replays_identically(mined_cv, tmp_path):
    _, data = mined_cv
    path = tmp_path / "hard.json"
    path.write_text(json.dumps(data))
    loaded = load_scenario_file(path)
    out = replay([ConstantVelocity(), LookaheadExpertPolicy()], loaded, source=str(path))
    cv, expert = out["policies"]["constant-velocity"], out["policies"]["lookahead-expert"]
    assert not cv["transfer"] and expert["transfer"]
    for entry, mine_rec, cert_rec in zip(loaded["scenarios"], cv["records"], expert["records"]):
        assert (mine_rec["scenario"], mine_rec["seed"]) == (entry["scenario"], entry["seed"])
        assert mine_rec["failure"] and mine_rec["collided"] == entry["policy"]["collided"]
        assert round(mine_rec["progress_m"], 4) == entry["policy"]["progress_m"]
        assert mine_rec["extra"]["steps"] == entry["policy"]["steps"]
        assert not cert_rec["failure"] and round(cert_rec["progress_m"], 4) == entry["certificate"]["progress_m"]


def test_a_draw_the_certificate_fails_is_never_kept():
    # constant velocity as its own certificate: every failure is also a certificate failure, so nothing is kept
    closed_loop._init_worker([ConstantVelocity(), ConstantVelocity()])
    base = mine_base(MineJob("sudden-brake", SEED, 3, DURATION))
    assert len(base["draws"]) == 3 and not base["found"]
    assert all(d["policy"]["failure"] and d["certificate"]["failure"] and not d["kept"] for d in base["draws"])
    # the lookahead expert attacked: its certificate is itself, so its failures can never count
    closed_loop._init_worker([LookaheadExpertPolicy(), LookaheadExpertPolicy()])
    base = mine_base(MineJob("sudden-brake", SEED, 1, DURATION, certify_all=True))
    assert not base["found"] and base["draws"][0]["certificate"] == base["draws"][0]["policy"]


def test_attack_success_table_counts_bases_and_certificate_failures():
    def base(scenario, found, cert_failures):
        draws = [{"certificate": {"failure": True}, "kept": False} for _ in range(cert_failures)]
        draws += [{"certificate": {"failure": False}, "kept": True}] if found else [{"certificate": None}]
        return {"scenario": scenario, "found": found, "draws": draws}

    table = attack_success_table([base("merge", True, 1), base("merge", False, 0), base("cut-in", True, 0)])
    assert table["merge"]["found"] == 1 and table["merge"]["n"] == 2 and table["merge"]["rate"] == 0.5
    assert table["merge"]["certificate_failed"] == 1 and table["merge"]["certified_draws"] == 2
    assert table["pooled"]["found"] == 2 and table["pooled"]["n"] == 3
    assert table["pooled"]["ci95"] == pytest.approx(list(wilson_interval(2, 3)))
    assert table["pooled"]["draws"] == 4


def test_mining_seeds_are_reserved_and_disjoint_from_evaluation():
    assert parse_seed_range("600000:600003") == [600000, 600001, 600002]
    for text in ("0:10", "650000:750000", "5", "a:b", "600010:600000"):
        with pytest.raises(ValueError) as err:
            parse_seed_range(text)
        assert "\n" not in str(err.value)
    for name, (low, high) in SEED_RANGES.items():  # each mining range is tiled by reserved mining ranges
        pieces = sorted(r for what, r in RESERVED_SEEDS.items() if "mining" in what and low <= r[0] < high)
        assert pieces and pieces[0][0] == low and pieces[-1][1] == high, name
        assert all(p[1] == q[0] for p, q in itertools.pairwise(pieces)), name
    with pytest.raises(ValueError, match="mining"):
        held_out_seeds(100_001)  # closed-loop evaluation seeds 500_000+ would run into the mining range


def _corrupt(data, where, value):
    bad = copy.deepcopy(data)
    target = bad
    for key in where[:-1]:
        target = target[key]
    target[where[-1]] = value
    return bad


@pytest.mark.parametrize(("where", "value", "expect"), [
    (("format",), "something-else", "'format'"),
    (("version",), 7, "'version' = 7"),
    (("search", "duration"), -3, "'search.duration' = -3"),
    (("scenarios",), {"a": 1}, "'scenarios'"),
    (("scenarios", 0, "scenario"), "nominal", "'scenarios[0].scenario' = \"nominal\""),
    (("scenarios", 0, "seed"), -1, "'scenarios[0].seed' = -1"),
    (("scenarios", 0, "adversary", "brake_decel"), 99.0, "'scenarios[0].adversary.brake_decel' = 99.0"),
    (("scenarios", 0, "adversary", "brake_decel"), "hard", "'scenarios[0].adversary.brake_decel'"),
    (("scenarios", 0, "adversary"), {"brake_decel": 7.0}, "'scenarios[0].adversary'"),
])
def test_bad_scenario_files_get_one_line_naming_file_key_and_value(mined_cv, tmp_path, where, value, expect):
    _, data = mined_cv
    assert data["scenarios"][0]["scenario"] == "sudden-brake"
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_corrupt(data, where, value)))
    with pytest.raises(ScenarioFileError) as err:
        load_scenario_file(path)
    message = str(err.value)
    assert "\n" not in message and str(path) in message and expect in message
    if "brake_decel' = 99.0" in expect:
        low, high = PARAMS["sudden-brake"]["brake_decel"].bounds
        assert f"[{low}, {high}]" in message  # the allowed range


def test_evaluate_refuses_a_broken_scenario_file_in_one_line(tmp_path, capsys):
    path = tmp_path / "hard.json"
    path.write_text('{"format": "focalad-mined-scenarios", "version": 1, "search": ')
    code = main(["evaluate", "--checkpoint", "pretrained/focalad-highway", "--closed-loop", str(path),
                 "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and str(path) in err and "JSON" in err


def test_mine_command_writes_the_file_and_refuses_bad_seeds(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the run directory goes to runs/mine/<name> under the working directory
    assert main(["mine", "--policy", "constant-velocity", "--base-seeds", "0:3", "--out",
                 str(tmp_path / "x.json"), "--name", "t"]) == 2
    assert "mining range" in capsys.readouterr().err
    out = tmp_path / "hard.json"
    code = main(["mine", "--policy", "constant-velocity", "--scenarios", "sudden-brake", "--base-seeds",
                 f"{SEED}:{SEED + 1}", "--budget", "1", "--set", f"duration={DURATION}", "--out", str(out),
                 "--name", "t"])
    assert code == 0
    data = load_scenario_file(out)
    assert data["search"]["duration"] == DURATION
    assert data["mined_against"] == {"name": "constant-velocity", "spec": "constant-velocity",
                                     "weights_sha256": None}
    assert data["search"]["base_seeds"] == [SEED, SEED + 1] and data["search"]["seed_range"] == "held-out"
    assert len(data["scenarios"]) == data["asr"]["pooled"]["found"] == 1
    assert "attack success" in capsys.readouterr().out


def test_report_replays_a_mined_file_for_every_policy(mined_cv, tmp_path):
    """`focalad-rl report --set suites=[hard.json]` scores its policies on the mined scenarios (issue 14)."""
    import json

    from focalad_rl.evaluation.closed_loop import ClosedLoopConfig
    from focalad_rl.report.cache import EvaluationCache
    from focalad_rl.report.results import PolicySpec, closed_loop_results

    _, data = mined_cv
    path = tmp_path / "hard.json"
    path.write_text(json.dumps(data))
    specs = [PolicySpec.from_source("constant-velocity", "reference", "constant-velocity"),
             PolicySpec.from_source("idm-planner", "reference", "idm-planner")]
    cache = EvaluationCache(tmp_path / "cache")
    result = closed_loop_results(specs, [str(path)], ClosedLoopConfig(), cache)
    mined = len(data["scenarios"])
    assert result["protocol"]["episodes"] == mined and result["protocol"]["mined"]
    cv = result["policies"]["constant-velocity"]["table"]["all"]
    assert cv["n"] == mined and cv["failure"]["events"] == mined  # it fails what was mined against it
    assert result["policies"]["idm-planner"]["table"]["all"]["n"] == mined
    again = closed_loop_results(specs, [str(path)], ClosedLoopConfig(), cache)  # cached by policy and file content
    assert again["policies"] == result["policies"] and cache.hits["closed_loop"] >= 2
