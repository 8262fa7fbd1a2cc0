"""Mining with a chosen certificate and attacker: a draw only a lane change escapes is kept with the search-expert
certificate and rejected with the lookahead expert's; the held-out CEM attacker mines within the same budget,
with the same certificate, from its own reproducible stream; ``focalad-rl mine`` records both choices."""

from __future__ import annotations

import pytest

from focalad_rl.cli import main
from focalad_rl.evaluation import closed_loop
from focalad_rl.evaluation.cem_attacker import CrossEntropySearch
from focalad_rl.evaluation.mining import SEED_RANGES, mine
from focalad_rl.evaluation.policies import ConstantVelocity, LookaheadExpertPolicy
from focalad_rl.evaluation.scenario_file import load_scenario_file
from focalad_rl.evaluation.search_expert_policy import SearchExpertPolicy

SEED = SEED_RANGES["held-out"][0]


def test_a_draw_only_a_lane_change_escapes_is_kept_only_with_the_search_expert_certificate():
    # tailgate, base 600000, draw 1 of budget 2: traffic ahead slows hard with a weak-braking tailgater behind;
    # braking in lane is hit from behind, the lookahead expert (it keeps its lane) crashes, a lane change escapes
    by = {}
    for certificate, driver in (("lookahead-expert", LookaheadExpertPolicy), ("search-expert", SearchExpertPolicy)):
        result = mine(ConstantVelocity(), ["tailgate"], [SEED], budget=2, certify_all=True, certificate=certificate)
        assert isinstance(closed_loop._POLICIES[1], driver) and result["certificate"] == certificate
        by[certificate] = result["bases"][0]["draws"][1]
    look, search = by["lookahead-expert"], by["search-expert"]
    assert look["adversary"] == search["adversary"] and look["policy"] == search["policy"]
    assert look["policy"]["failure"]
    assert look["certificate"]["failure"] and not look["kept"]
    assert not search["certificate"]["failure"] and search["kept"]


def test_bad_certificate_or_attacker_names_are_refused_in_one_line():
    with pytest.raises(ValueError, match="certificate 'oracle'"):
        mine(ConstantVelocity(), ["tailgate"], [SEED], certificate="oracle")
    with pytest.raises(ValueError, match="attacker 'grid'"):
        mine(ConstantVelocity(), ["tailgate"], [SEED], attacker="grid")


def test_the_cem_attacker_mines_within_the_budget_from_its_own_reproducible_stream():
    budget = 3
    result = mine(ConstantVelocity(), ["sudden-brake"], [SEED, SEED + 1], budget=budget, attacker="cem")
    assert result["attacker"] == "cem" and result["certificate"] == "lookahead-expert"
    for base in result["bases"]:
        draws = base["draws"]
        assert 1 <= len(draws) <= budget and base["found"] == any(d["kept"] for d in draws)
        assert not base["found"] or draws[-1]["kept"]  # it stops at the first kept draw
        for d in draws:
            assert d["kept"] == (d["policy"]["failure"] and not d["certificate"]["failure"])
        # the draws are the CEM's proposals, given what it observed: replaying them gives the same parameters
        search = CrossEntropySearch(base["scenario"], base["seed"], budget)
        for d in draws:
            assert search.propose() == d["adversary"]
            search.observe(d["policy"], d["certificate"])
    assert result["asr"]["pooled"]["found"] >= 1  # constant velocity meets a braking lead


def test_mine_command_records_attacker_and_certificate(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "hard.json"
    code = main(["mine", "--policy", "constant-velocity", "--scenarios", "sudden-brake", "--base-seeds",
                 f"{SEED}:{SEED + 1}", "--budget", "1", "--attacker", "cem", "--set", "certificate=search-expert",
                 "--out", str(out), "--name", "t"])
    assert code == 0
    data = load_scenario_file(out)
    assert data["search"]["method"] == "cem" and data["certificate"] == "search-expert"
    assert "certificate search-expert" in capsys.readouterr().out
    assert main(["mine", "--policy", "constant-velocity", "--base-seeds", f"{SEED}:{SEED + 1}",
                 "--set", "certificate=oracle", "--name", "u"]) == 2
    assert "certificate" in capsys.readouterr().err
