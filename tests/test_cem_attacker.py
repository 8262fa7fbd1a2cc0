"""The held-out attacker (cross-entropy method over the adversary parameters): reproducible from its seed, inside
the ranges, within its budget, and it concentrates on what is severe where the random search does not."""

from __future__ import annotations

import numpy as np
import pytest

from focalad_rl.envs.adversaries import PARAMS
from focalad_rl.evaluation.cem_attacker import CrossEntropySearch, severity_key
from focalad_rl.evaluation.mining import SEED_RANGES, candidate_params

SEED = SEED_RANGES["held-out"][0]
SCENARIO = "tailgate"


def normalised(scenario: str, params: dict[str, float]) -> np.ndarray:
    """Draw → t in [0, 1]^D (0 mild end, 1 severe end)."""
    return np.array([(params[n] - s.mild) / (s.severe - s.mild) for n, s in PARAMS[scenario].items()])


def toy_outcome(t: np.ndarray, target: np.ndarray) -> dict:
    """A policy that never fails and passes closest (gap in m) when the draw is at ``target``."""
    return {"failure": False, "min_gap_m": float(100.0 * np.linalg.norm(t - target))}


def run_search(seed: int, budget: int, target: np.ndarray) -> list[dict[str, float]]:
    search = CrossEntropySearch(SCENARIO, seed, budget)
    draws = []
    for _ in range(budget):
        draws.append(search.propose())
        search.observe(toy_outcome(normalised(SCENARIO, draws[-1]), target), None)
    return draws


TARGET = np.array([0.9, 0.1, 0.9, 0.1, 0.9, 0.1])  # off the diagonal the stratified random search walks along


def test_same_seed_same_candidates_other_seed_other_candidates():
    assert run_search(SEED, 8, TARGET) == run_search(SEED, 8, TARGET)
    assert run_search(SEED, 8, TARGET) != run_search(SEED + 1, 8, TARGET)


def test_every_draw_lies_inside_the_ranges_and_names_every_parameter():
    for scenario, specs in PARAMS.items():
        search = CrossEntropySearch(scenario, SEED, 8)
        for _ in range(8):
            draw = search.propose()
            assert set(draw) == set(specs)
            assert all(specs[n].bounds[0] <= v <= specs[n].bounds[1] for n, v in draw.items())
            search.observe({"failure": False, "min_gap_m": 5.0}, None)


def test_the_budget_is_respected():
    search = CrossEntropySearch(SCENARIO, SEED, 3)
    for _ in range(3):
        search.propose()
        search.observe({"failure": False, "min_gap_m": 1.0}, None)
    with pytest.raises(RuntimeError, match="budget"):
        search.propose()
    with pytest.raises(RuntimeError, match="observe"):
        CrossEntropySearch(SCENARIO, SEED, 3).observe({"failure": False}, None)


def test_cem_concentrates_on_the_severe_corner_where_random_search_does_not():
    budget = 32
    cem, random = [], []
    for seed in range(SEED, SEED + 5):
        cem_draws = run_search(seed, budget, TARGET)
        last_round = cem_draws[-CrossEntropySearch(SCENARIO, seed, budget).population:]
        cem.append(np.mean([np.linalg.norm(normalised(SCENARIO, d) - TARGET) for d in last_round]))
        random.append(np.mean([np.linalg.norm(normalised(SCENARIO, candidate_params(SCENARIO, seed, j, budget))
                                              - TARGET) for j in range(budget)]))
    first_round = np.mean([np.linalg.norm(normalised(SCENARIO, d) - TARGET) for d in run_search(SEED, budget,
                                                                                             TARGET)[:8]])
    # the last round sits >= 30 % closer to the target than the random draws and than its own first round
    # (which starts in the severe half, far from this half-mild corner)
    assert np.mean(cem) < 0.7 * np.mean(random) and np.mean(cem) < 0.7 * first_round


def test_severity_ranks_kept_draws_first_and_rejected_ones_last():
    kept = severity_key({"failure": True}, {"failure": False})
    near = severity_key({"failure": False, "min_gap_m": 0.5}, None)
    far = severity_key({"failure": False, "min_gap_m": 20.0}, None)
    rejected = severity_key({"failure": True}, {"failure": True})
    assert sorted([far, rejected, near, kept]) == [kept, near, far, rejected]
