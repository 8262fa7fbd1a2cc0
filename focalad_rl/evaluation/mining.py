"""Adversary mining: search a scenario's adversary parameters for draws the policy under test fails while a safe
driver exists (CAT / Challenger style), and the attack success rate (ASR) at a fixed budget.

A *base episode* is (scenario, seed): the seed fixes the road, the ego's lane and the background traffic. A
*draw* fixes every adversary parameter of that scenario by name (``envs/adversaries.py`` ranges), so replaying
(scenario, seed, parameters) reproduces the episode exactly: the env draws the same random numbers whatever the
parameter values (``sample_params`` always consumes its RNG), and ``reset(seed)`` rebuilds the simulator, which
is what "search in copies of the simulator" needs. Search: severity-stratified random search
(:func:`candidate_params`), ``budget`` candidates per base episode over each parameter's full range from
``np.random.default_rng([seed, j, budget, scenario index, SALT])``, so a run is reproducible and two policies
mined on the same base seeds and budget see the same candidates (the adaptive comparison is paired).

A draw is *kept* only when the policy fails it (any ending but the time limit) **and** the certificate, a
privileged driver through the same 2 Hz interface, survives it (Challenger discards scenes no safe driver passes).
The certificate is named (:data:`CERTIFICATES`): the :class:`~focalad_rl.envs.lookahead.LookaheadExpert`
(default; it keeps its lane) or the :class:`~focalad_rl.envs.search_expert.SearchExpert` (lane × acceleration
candidates in copies of the simulator: it also certifies draws that only a lane change escapes). The search of a base episode stops at its first kept draw; the
**attack success rate at budget B** is the share of base episodes with a kept draw, per scenario and pooled,
with 95 % Wilson intervals. ``certify_all`` plays every candidate with both drivers (calibration: how often
the certificate itself fails the draws the search looks at).

The attacker is named too (:data:`ATTACKERS`): ``random``, the search above (the one fine-tuning's online pool
uses), or ``cem``, the cross-entropy method of :mod:`focalad_rl.evaluation.cem_attacker` (held out from training),
with the same budget, certificate and stopping rule. Every outcome records ``min_gap_m``, the smallest bumper gap
the driver left to a vehicle in its path (the CEM's severity below a failure).

Base seeds come from the reserved mining ranges of :data:`~focalad_rl.evaluation.closed_loop.RESERVED_SEEDS`:
``held-out`` (600_000 … 699_999) for evaluation sets, ``training`` (700_000 … 799_999) for pools mined during
fine-tuning, both disjoint from training, validation and closed-loop evaluation seeds.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from focalad_rl.envs.config import check_env_section
from focalad_rl.envs.registry import PARAMS, SCENARIOS
from focalad_rl.episode_log import LENGTH, WIDTH, X, Y
from focalad_rl.evaluation import closed_loop
from focalad_rl.evaluation.cem_attacker import NO_GAP, CrossEntropySearch
from focalad_rl.evaluation.closed_loop import EpisodeJob, _init_worker, run_episode
from focalad_rl.evaluation.policies import EvaluablePolicy, LookaheadExpertPolicy
from focalad_rl.evaluation.search_expert_policy import SearchExpertPolicy
from focalad_rl.metrics.intervals import wilson_interval

SEED_RANGES = {"held-out": (600_000, 700_000), "training": (700_000, 800_000)}  # [low, high)
SALT = 0x5EA6C4  # separates the candidate stream from every other use of the base seed
#: the drivers a draw can be certified with, by name; CERTIFICATE is the default
CERTIFICATES = {"lookahead-expert": LookaheadExpertPolicy, "search-expert": SearchExpertPolicy}
CERTIFICATE = "lookahead-expert"
ATTACKERS = ("random", "cem")


@dataclass(frozen=True)
class MineJob:
    """The search of one base episode: scenario, seed, budget B, episode duration (s), certify every draw,
    further env config (the env section; both drivers play in it), attacker (:data:`ATTACKERS`)."""

    scenario: str
    seed: int
    budget: int
    duration: float
    certify_all: bool = False
    env: dict[str, Any] = field(default_factory=dict)
    attacker: str = "random"


def seed_range_of(seeds: Sequence[int]) -> str:
    """Name of the mining range holding every seed; one-line ``ValueError`` otherwise."""
    low, high = min(seeds), max(seeds)
    for name, (a, b) in SEED_RANGES.items():
        if a <= low and high < b:
            return name
    ranges = ", ".join(f"{n} {a}:{b}" for n, (a, b) in SEED_RANGES.items())
    raise ValueError(f"mining base seeds {low} … {high} must lie inside one mining range ({ranges}), disjoint "
                     "from training and evaluation seeds")


def parse_seed_range(text: str) -> list[int]:
    """``"A:B"`` → ``[A, …, B - 1]`` (one-line ``ValueError`` naming the text and the mining ranges)."""
    low, sep, high = text.partition(":")
    try:
        seeds = list(range(int(low), int(high))) if sep else []
    except ValueError:
        seeds = []
    if not seeds:
        raise ValueError(f"--base-seeds {text!r} must be A:B with integers A < B (e.g. 600000:600010)")
    seed_range_of(seeds)
    return seeds


def candidate_params(scenario: str, seed: int, draw: int, budget: int = 8) -> dict[str, float]:
    """Draw ``draw`` (0 … budget-1) of base episode (``scenario``, ``seed``).

    Severity-stratified random search: draw j gets a severity ``d_j = (j + U) / budget`` (one per stratum of
    [0, 1]) and every parameter the env's own rule around it, ``t = clip(d_j + (u - 0.5) / 2, 0, 1)``, value
    ``mild + t (severe - mild)``. So the draws cover the full ranges, and every budget also tries draws where
    most parameters are severe at once (independent uniform draws almost never do with 5-7 parameters).
    """
    rng = np.random.default_rng([int(seed), int(draw), int(budget), SCENARIOS.index(scenario), SALT])
    severity = (draw + rng.random()) / budget
    out = {}
    for name, spec in PARAMS[scenario].items():
        t = float(np.clip(severity + (rng.random() - 0.5) / 2, 0.0, 1.0))
        out[name] = round(spec.mild + t * (spec.severe - spec.mild), 6)  # rounded: the file stores what ran
    return out


def path_gap(log) -> float:
    """Smallest bumper gap (m, >= 0) between the ego and a vehicle in its path (their widths overlap laterally)
    over an episode's decisions (t >= 0) of a ground-truth ``log``; :data:`NO_GAP` when none was in its path."""
    best = NO_GAP
    for snap in log.snapshots:
        if snap.time < -1e-9:
            continue
        ego, others = snap.states[0], snap.states[1:]
        ahead_or_behind = np.abs(others[:, Y] - ego[Y]) < (others[:, WIDTH] + ego[WIDTH]) / 2
        if ahead_or_behind.any():
            gaps = np.abs(others[ahead_or_behind, X] - ego[X]) - (others[ahead_or_behind, LENGTH] + ego[LENGTH]) / 2
            best = min(best, float(gaps.min()))
    return max(best, 0.0)


def _episode(policy: int, job: MineJob, params: dict[str, float]) -> dict[str, Any]:
    episode = EpisodeJob(policy, job.scenario, job.seed, 0, 0.5, job.duration, tuple(params.items()), job.env)
    record = run_episode(episode)
    # the episode's env is the worker's cached one (same key as run_episode's): read the gap off its log
    config = {**closed_loop._POLICIES[policy].env_config, "difficulty": episode.difficulty,
              "duration": episode.duration, **episode.env}
    log = closed_loop._env(job.scenario, config).unwrapped.ground_truth
    return {"failure": bool(record.failure), "collided": bool(record.collided), "off_road": bool(record.off_road),
            "progress_m": round(float(record.progress_m), 4), "steps": int(record.extra["steps"]),
            "min_gap_m": round(path_gap(log), 3)}


def mine_base(job: MineJob) -> dict[str, Any]:
    """Search one base episode with the pool's policies ``[policy, certificate]`` (worker function).

    Returns ``{"scenario", "seed", "found", "draws": [{"draw", "adversary", "policy": outcome, "certificate":
    outcome or None, "kept", "wall_s"}, ...]}``; an outcome is ``{"failure", "collided", "off_road",
    "progress_m", "steps", "min_gap_m"}``.
    """
    policy, certifier = closed_loop._POLICIES[0], closed_loop._POLICIES[1]
    # the certificates are deterministic: mining one against itself needs no second episode
    self_certifying = type(policy) is type(certifier) and isinstance(policy, tuple(CERTIFICATES.values()))
    cem = CrossEntropySearch(job.scenario, job.seed, job.budget) if job.attacker == "cem" else None
    draws, found = [], False
    for j in range(job.budget):
        start = time.perf_counter()
        params = cem.propose() if cem is not None else candidate_params(job.scenario, job.seed, j, job.budget)
        mine = _episode(0, job, params)
        certificate = None
        if mine["failure"] or job.certify_all:
            certificate = mine if self_certifying else _episode(1, job, params)
        if cem is not None:
            cem.observe(mine, certificate)
        kept = bool(mine["failure"] and not certificate["failure"])
        draws.append({"draw": j, "adversary": params, "policy": mine, "certificate": certificate, "kept": kept,
                      "wall_s": round(time.perf_counter() - start, 3)})
        found = found or kept
        if found and not job.certify_all:
            break
    return {"scenario": job.scenario, "seed": job.seed, "found": found, "draws": draws}


def attack_success_table(bases: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """ASR per scenario and pooled (key ``"pooled"``): ``{"found", "n", "rate", "ci95": [low, high]}``, plus the
    certificate's failures among the draws it played (``"certificate_failed"``, ``"certified_draws"``)."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for base in bases:
        groups.setdefault(base["scenario"], []).append(base)
    groups = {**dict(sorted(groups.items())), "pooled": list(bases)}
    table = {}
    for name, group in groups.items():
        found = sum(b["found"] for b in group)
        played = [d["certificate"] for b in group for d in b["draws"] if d["certificate"] is not None]
        table[name] = {"found": found, "n": len(group), "rate": found / len(group) if group else 0.0,
                       "ci95": list(wilson_interval(found, len(group))),
                       "certificate_failed": sum(c["failure"] for c in played), "certified_draws": len(played),
                       "draws": sum(len(b["draws"]) for b in group)}
    return table


def mine(policy: EvaluablePolicy, scenarios: Sequence[str], seeds: Sequence[int], budget: int = 8,
         duration: float = 15.0, workers: int = 1, certify_all: bool = False,
         env: dict[str, Any] | None = None, certificate: str = CERTIFICATE,
         attacker: str = "random") -> dict[str, Any]:
    """Mine every (scenario, seed) base episode against ``policy``; ``env``: further env config of every episode
    (keys of :data:`~focalad_rl.evaluation.closed_loop.OWN_ENV_KEYS` refused); ``certificate``: a name of
    :data:`CERTIFICATES`; ``attacker``: one of :data:`ATTACKERS`.

    Returns ``{"bases": [mine_base result, ...], "asr": attack_success_table, "wall_s", "certificate",
    "attacker"}`` (bases in scenario, then seed order).
    """
    if budget < 1:
        raise ValueError(f"mining budget = {budget} must be at least 1")
    if certificate not in CERTIFICATES:
        raise ValueError(f"mining certificate {certificate!r} is not one of {list(CERTIFICATES)}")
    if attacker not in ATTACKERS:
        raise ValueError(f"mining attacker {attacker!r} is not one of {list(ATTACKERS)}")
    seed_range_of(seeds)
    env = dict(env or {})
    check_env_section(env, closed_loop.OWN_ENV_KEYS, "mine")
    jobs = [MineJob(s, int(seed), int(budget), float(duration), certify_all, env, attacker)
            for s in scenarios for seed in seeds]
    policies = [policy, CERTIFICATES[certificate]()]
    start = time.perf_counter()
    if workers <= 1:
        _init_worker(policies)
        bases = [mine_base(job) for job in jobs]
    else:
        with mp.get_context("spawn").Pool(workers, initializer=_init_worker, initargs=(policies,)) as pool:
            bases = pool.map(mine_base, jobs, chunksize=1)  # one base per task: search lengths vary a lot
    return {"bases": bases, "asr": attack_success_table(bases), "wall_s": round(time.perf_counter() - start, 2),
            "certificate": certificate, "attacker": attacker}
