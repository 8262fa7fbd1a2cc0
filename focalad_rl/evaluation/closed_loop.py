"""Closed-loop evaluation: drive each policy through the scenario suite on the same held-out episodes.

Protocol. A suite is a list of scenario types ("nominal" → focalad/nominal-v0; "adversarial" → each of the five
adversarial scenario ids separately). Episode i of every scenario uses seed ``seed_base + i`` (default 500_000,
the validation block; the test block's 800_000+ only for ``evaluate --protocol test``; every range of the project
in :mod:`focalad_rl.evaluation.protocol`), and every compared policy plays exactly those (scenario, seed) pairs,
so differences are paired.

Per episode an :class:`~focalad_rl.metrics.episode_metrics.EpisodeRecord`:

* collided: the ego crashed; off_road: it left the road; ending: how it ended (:func:`~focalad_rl.metrics.episode_metrics.episode_ending`);
  completed: the ending is the time limit (``duration``: truncated, not terminated) or the end of a finite road
  (a stock env's own termination without a collision, ``info["end_of_road"]``: merge-v0 past its merge);
* reward: our reward summed over the decisions; stock_reward: highway-env's own (``info["stock_reward"]``) summed
  the same way, on a stock env only (None elsewhere);
* progress_m: ego x at the end minus ego x at the first decision (t = 0), m, from the ground-truth log (the env's
  ``info["distance"]`` also counts the 1.5 s warm-up);
* route_m: ``speed_limit × duration`` — the distance a car at the limit covers in the episode's time. Chosen over
  "the expert's distance on the same seed" because it needs no extra roll-outs, is the same for every policy and
  does not shrink when the expert itself stops or crashes; route completion therefore reads "fraction of the
  distance at the speed limit" and even a good driver in slower traffic scores below 1;
* mean_speed / traffic_speed: means over decision steps of ``info["speed"]`` and ``info["traffic_speed"]``
  (mean speed of vehicles within 60 m), m/s;
* comfort_fraction: :func:`~focalad_rl.metrics.comfort.comfort_fraction` of the ego's 2 Hz ground-truth trajectory
  (x, y, heading of snapshot row 0 for t >= 0), dt = 0.5 s;
* extra["lane_changes"]: decisions after which the ego's lane id (``vehicle.lane_index[2]``) differs from the one
  before it (:func:`count_lane_changes`), with extra["steps"] and extra["time_s"] (s driven after t = 0).

Aggregates come from :func:`~focalad_rl.metrics.episode_metrics.closed_loop_table`: per scenario the collision and
success rates with 95 % Wilson intervals, route completion, progress, efficiency, comfort, driving score; the
pooled adversarial group, per-scenario abilities and the adversarial/nominal collision increase factor.

``workers > 1`` runs episodes in a spawn-context pool; every worker imports highway-env and the suite itself,
keeps one env per (scenario, config) and receives the policies once (they load their weights lazily).

``env`` (the ``env:`` section of ``focalad-rl evaluate`` and ``mine``) is further env config merged into every
episode's config after the protocol's keys and the policy's; the keys those set (:data:`OWN_ENV_KEYS`) are
refused there. An empty section changes nothing, and the protocol records it only when it is not empty.

Shifted conditions (:mod:`focalad_rl.envs.shifts`: detection noise, denser traffic, 3 or 5 lanes, another ego
speed; none of them trained on). The suite word ``shift`` (every shift) or ``shift:<name>`` (one) plays the other
suites given (the adversarial suite when there are none) unshifted and under each shift, on the same seeds, every
policy alike; each shift's env keys are merged after the ``env`` section's, which may not set them. The result
keeps the unshifted episodes where a plain run has them and adds, per policy, ``"shifts": {name: {"table",
"records", "wall_s"}}`` (each record's ``extra["shift"]`` names its shift) and, per policy and shift,
``"shift_summary"`` (:func:`~focalad_rl.metrics.degradation.shift_degradation`: failure with its Wilson
interval, the unshifted failure, their ratio).
"""

from __future__ import annotations

import json
import multiprocessing as mp
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import gymnasium as gym
import highway_env  # noqa: F401  (a spawned worker starts with an empty registry)
import numpy as np

import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids)
from focalad_rl.config import param
from focalad_rl.envs.config import check_env_section
from focalad_rl.envs.registry import ADVERSARIAL, SCENARIOS
from focalad_rl.envs.shifts import (
    SHIFT_SUITE,
    SHIFTS,
    check_shift_env,
    shift_names,
    shifted_env,
    split_shifts,
)
from focalad_rl.envs.stock import stock_scenario
from focalad_rl.episode_log import HEADING, X, Y
from focalad_rl.evaluation.policies import EvaluablePolicy
from focalad_rl.evaluation.protocol import (
    BLOCKS,
    RESERVED_SEEDS,  # noqa: F401  (its home moved; old imports still work)
    check_evaluation_seeds,
)
from focalad_rl.evaluation.stock_agent import play_native_episode
from focalad_rl.metrics.comfort import comfort_fraction
from focalad_rl.metrics.degradation import shift_degradation
from focalad_rl.metrics.episode_metrics import (
    COMPLETING_ENDINGS,
    EpisodeRecord,
    closed_loop_table,
    count_lane_changes,
    episode_ending,
)
from focalad_rl.scene import POLICY_DT, env_id

#: the adversarial suite is every registered scenario with an adversary (envs/registry.py)
SUITES: dict[str, Sequence[str]] = {"nominal": ("nominal",), "adversarial": ADVERSARIAL}
HELD_OUT_SEED_BASE = BLOCKS["validation"].closed_loop[0]
ROUTE = "speed_limit x duration"
#: env keys a closed-loop episode sets itself: the protocol's (difficulty, duration), a mined draw's adversary,
#: and the policy adapters' (ego_driver for the expert, action for the discrete SB3 policy)
OWN_ENV_KEYS = ("difficulty", "duration", "adversary", "ego_driver", "action")


@dataclass
class ClosedLoopConfig:
    """The protocol's knobs (``focalad-rl evaluate`` section ``closed_loop``)."""

    episodes_per_scenario: int = param(20, low=1, high=100_000, doc="episodes per scenario type")
    seed_base: int = param(HELD_OUT_SEED_BASE, low=0, doc="episode i uses seed seed_base + i")
    difficulty: float = param(0.5, low=0.0, high=1.0, doc="adversary difficulty")
    duration: float = param(15.0, low=1.0, high=300.0, doc="s per episode")
    workers: int = param(1, low=1, high=64, doc="processes (spawn pool over episodes)")


@dataclass(frozen=True)
class EpisodeJob:
    """One episode: which policy (index into the pool's list), scenario, seed, episode index, protocol."""

    policy: int
    scenario: str
    seed: int
    episode: int
    difficulty: float
    duration: float
    #: adversary parameters fixed by name, ((name, value), ...): a mined draw; () = drawn at ``difficulty``
    adversary: tuple[tuple[str, float], ...] = ()
    #: further env config (the command's env section), merged after the protocol's and the policy's keys
    env: dict[str, Any] = field(default_factory=dict)
    #: the shifted condition ``env`` holds (envs/shifts.py), "" for none: recorded as the record's extra["shift"]
    shift: str = ""


def suite_scenarios(suites: Sequence[str], allow_shifts: bool = False) -> list[str]:
    """Scenario names of the given suites ("nominal", "adversarial", one scenario name such as "sudden-brake",
    or a stock highway-env id such as "stock:highway-v0", played as scenario "stock-highway"), in the order
    given, without repeats.

    Shift words (``shift``, ``shift:<name>``) name conditions, not scenarios: with ``allow_shifts`` (what
    :func:`compare_closed_loop` plays) the scenarios are the other suites', the adversarial suite's when there
    are none, and a stock env is refused (it has none of the keys a shift changes); without it a shift word is
    refused. ValueError, one line, for an unknown suite or shift."""
    base, shifts = split_shifts(suites)
    if shifts and not allow_shifts:
        word = next(w for w in suites if shift_names(w) is not None)
        raise ValueError(f"closed-loop suite '{word}': shifted conditions are played by `focalad-rl evaluate "
                         "--closed-loop` only")
    out: list[str] = []
    for suite in base or (("adversarial",) if shifts else ()):
        stock = stock_scenario(suite)  # highway-env's own env, e.g. stock:highway-v0
        if stock is not None and shifts:
            raise ValueError(f"closed-loop suite '{suite}' cannot be played under '{SHIFT_SUITE}': highway-env's "
                             "own envs have none of the env keys a shift changes")
        if stock is not None:
            suite = stock
        elif suite not in SUITES and suite not in SCENARIOS:
            raise ValueError(f"unknown closed-loop suite '{suite}' (known: {', '.join(SUITES)}, {SHIFT_SUITE}, "
                             f"{SHIFT_SUITE}:<name>, or one scenario of {', '.join(SCENARIOS)})")
        out += [s for s in SUITES.get(suite, (suite,)) if s not in out]
    return out


def held_out_seeds(episodes_per_scenario: int, seed_base: int = HELD_OUT_SEED_BASE,
                   allow_test: bool = False) -> list[int]:
    """``[seed_base, …, seed_base + n - 1]``; raises unless the range lies inside one protocol block's
    closed-loop seeds (the test block's only with ``allow_test``) or touches no reserved range
    (:func:`~focalad_rl.evaluation.protocol.check_evaluation_seeds`)."""
    low, high = seed_base, seed_base + episodes_per_scenario
    check_evaluation_seeds(low, high, allow_test)
    return list(range(low, high))


def compare_closed_loop(policies: Sequence[EvaluablePolicy], suites: Sequence[str] = ("nominal", "adversarial"),
                        episodes_per_scenario: int = 20, seed_base: int = HELD_OUT_SEED_BASE,
                        difficulty: float = 0.5, duration: float = 15.0, workers: int = 1,
                        env: dict[str, Any] | None = None, allow_test: bool = False) -> dict[str, Any]:
    """Run every policy on the same held-out episodes; ``env``: further env config of every episode (keys of
    :data:`OWN_ENV_KEYS` refused); ``allow_test``: the seeds may be the test block's (``evaluate --protocol test``).
    Shift words among ``suites`` play the scenarios unshifted and under each shift (the module docstring).

    Returns (JSON-able):
        ``{"protocol": {suites, scenarios, episodes_per_scenario, seed_base, seeds: {scenario: [seed, …]},
        difficulty, duration, route[, env][, shifts: {name: {"env", "doc"}}]}, "policies": {name: {"env_config",
        "table": closed_loop_table, "records": [EpisodeRecord as dict, …], "wall_s"[, "shifts": {name: {"table",
        "records", "wall_s"}}]}}[, "shift_summary": {policy: {shift: shift_degradation}}]}`` (``env`` only when
        given and not empty; the shift parts only with shifts; table, records and wall_s are the unshifted ones).
    """
    names = [p.name for p in policies]
    if len(set(names)) != len(names):
        raise ValueError(f"policy names must be unique, got {names}")
    env = dict(env or {})
    check_env_section(env, OWN_ENV_KEYS, "closed loop")
    scenarios = suite_scenarios(suites, allow_shifts=True)
    _, shifts = split_shifts(suites)
    native = [p.name for p in policies if getattr(p, "native_stock", False)]
    ours = [s for s in scenarios if stock_scenario(s) is None]
    if native and (ours or env):
        raise ValueError(f"{native[0]} acts in highway-env's own envs only (stock:<id> suites, no env section); "
                         f"got {', '.join(ours) or 'an env section'}")
    stock = [s for s in scenarios if stock_scenario(s) is not None]
    drivers = [p.name for p in policies if p.env_config.get("ego_driver", "policy") != "policy"]
    if stock and drivers:
        raise ValueError(f"{drivers[0]} drives the ego inside our suite's simulator and cannot play {stock[0]} "
                         "(highway-env's own env): leave it out (report: --set references=[...])")
    check_shift_env(env, shifts)
    seeds = held_out_seeds(episodes_per_scenario, seed_base, allow_test)
    jobs = [EpisodeJob(k, scenario, seed, i, float(difficulty), float(duration), env=shifted_env(env, shift),
                       shift=shift)
            for k in range(len(policies)) for shift in ("", *shifts) for scenario in scenarios
            for i, seed in enumerate(seeds)]
    records = _run_jobs(list(policies), jobs, workers)
    described = {name: {"env": dict(SHIFTS[name].env), "doc": SHIFTS[name].doc} for name in shifts}
    result = {"protocol": {"suites": list(suites), "scenarios": scenarios,
                           "episodes_per_scenario": int(episodes_per_scenario), "seed_base": int(seed_base),
                           "seeds": {s: list(seeds) for s in scenarios}, "difficulty": float(difficulty),
                           "duration": float(duration), "route": ROUTE, **({"env": env} if env else {}),
                           **({"shifts": described} if shifts else {})},
              "policies": {}}
    for k, policy in enumerate(policies):
        played = {shift: [r for job, r in zip(jobs, records) if job.policy == k and job.shift == shift]
                  for shift in ("", *shifts)}
        entry = {"env_config": dict(policy.env_config), **_part(played[""])}
        if shifts:
            entry["shifts"] = {shift: _part(played[shift]) for shift in shifts}
            result.setdefault("shift_summary", {})[policy.name] = {
                shift: shift_degradation(played[""], played[shift]) for shift in shifts}
        result["policies"][policy.name] = entry
    return result


def _part(records: list[EpisodeRecord]) -> dict[str, Any]:
    """One condition's episodes of one policy: ``{"table", "records", "wall_s"}``."""
    return {"table": closed_loop_table(records), "records": [_record_dict(r) for r in records],
            "wall_s": round(float(sum(r.extra["wall_s"] for r in records)), 3)}


def evaluate_closed_loop(policy: EvaluablePolicy, suites: Sequence[str] = ("nominal", "adversarial"),
                         episodes_per_scenario: int = 20, seed_base: int = HELD_OUT_SEED_BASE,
                         difficulty: float = 0.5, duration: float = 15.0, workers: int = 1,
                         env: dict[str, Any] | None = None) -> dict[str, Any]:
    """One policy through the protocol: ``{"policy", "protocol", "env_config", "table", "records", "wall_s"}``,
    with shifts also ``"shifts"`` and its ``"shift_summary"`` (see :func:`compare_closed_loop`; the same arguments
    give the same episodes)."""
    both = compare_closed_loop([policy], suites, episodes_per_scenario, seed_base, difficulty, duration, workers,
                               env)
    summary = both.get("shift_summary", {}).get(policy.name)
    return {"policy": policy.name, "protocol": both["protocol"], **both["policies"][policy.name],
            **({"shift_summary": summary} if summary is not None else {})}


def _run_jobs(policies: list[EvaluablePolicy], jobs: list[EpisodeJob], workers: int) -> list[EpisodeRecord]:
    if workers <= 1:
        _init_worker(policies)
        return [run_episode(job) for job in jobs]
    chunk = max(1, len(jobs) // (4 * workers))  # a few chunks per worker keep both cores busy to the end
    with mp.get_context("spawn").Pool(workers, initializer=_init_worker, initargs=(policies,)) as pool:
        return pool.map(run_episode, jobs, chunksize=chunk)


_POLICIES: list[EvaluablePolicy] = []  # per-process: the pool initializer sets them once
_ENVS: dict[tuple, Any] = {}  # per-process env cache: building the road network is not free


def _init_worker(policies: list[EvaluablePolicy]) -> None:
    _POLICIES[:] = policies


def _env(scenario: str, config: dict[str, Any]):
    key = (scenario, json.dumps(config, sort_keys=True))
    if key not in _ENVS:
        _ENVS[key] = gym.make(env_id(scenario), config=config)
    return _ENVS[key]


def run_episode(job: EpisodeJob) -> EpisodeRecord:
    """Play one episode with ``_POLICIES[job.policy]`` and measure it (the pool's worker function)."""
    return play_episode(_POLICIES[job.policy], job)


#: called at every decision, before the action is applied: (obs, info, action, env); info is the one that came
#: with obs (reset's or the last step's: ``info["agent_ids"]`` maps obs's agent slots to vehicle ids)
DecisionObserver = Callable[[dict, dict, Any, Any], None]


def play_episode(policy: EvaluablePolicy, job: EpisodeJob, on_decision: DecisionObserver | None = None
                 ) -> EpisodeRecord:
    """Play ``job``'s episode with ``policy`` (``job.policy`` is not read) and measure it; ``on_decision`` sees
    every decision (e.g. a measurement of where the policy looks) and changes nothing. An agent of highway-env's
    own interface (``native_stock``: :mod:`focalad_rl.evaluation.stock_agent`) plays the stock env itself."""
    if getattr(policy, "native_stock", False):
        if on_decision is not None:
            raise ValueError(f"{policy.name} plays highway-env's own env: it has no scene to observe decisions in")
        return play_native_episode(policy, job)
    config = {**policy.env_config, "difficulty": job.difficulty, "duration": job.duration, **job.env}
    env = _env(job.scenario, config)
    start = time.perf_counter()
    overrides = dict(job.adversary)
    # a cached env keeps its config: set the adversary when this job has one or the last job left one
    options = {"config": {"adversary": overrides}} if overrides or env.unwrapped.config["adversary"] else None
    obs, info = env.reset(seed=job.seed, options=options)
    speeds, traffic, rewards, stock_rewards = [], [], [], []
    terminated = truncated = False
    if hasattr(policy, "reset"):  # a policy with memory (the escape rule's lane change) starts afresh
        policy.reset()
    privileged = getattr(policy, "privileged", False)  # e.g. the lookahead expert copies the simulator
    lanes = [env.unwrapped.vehicle.lane_index[2]]
    while not (terminated or truncated):
        action = policy.act(obs, env) if privileged else policy.act(obs)
        if on_decision is not None:
            on_decision(obs, info, action, env)
        obs, reward, terminated, truncated, info = env.step(action)
        speeds.append(float(info["speed"]))
        traffic.append(float(info["traffic_speed"]))
        rewards.append(float(reward))
        lanes.append(env.unwrapped.vehicle.lane_index[2])
        if "stock_reward" in info:  # a stock env (envs/stock.py): highway-env's own reward beside ours
            stock_rewards.append(float(info["stock_reward"]))
    base = env.unwrapped
    log = base.ground_truth
    if log.scenario != job.scenario:
        raise RuntimeError(f"{env_id(job.scenario)} played scenario '{log.scenario}'")
    ego = np.array([s.states[0, [X, Y, HEADING]] for s in log.snapshots if s.time >= -1e-9])  # [T, 3] world
    ending = episode_ending(terminated, info["crashed"], info["on_road"], info["end_of_road"])
    return EpisodeRecord(
        scenario=job.scenario, seed=job.seed, episode=job.episode,
        collided=bool(info["crashed"]), off_road=not bool(info["on_road"]),
        completed=ending in COMPLETING_ENDINGS, ending=ending,
        reward=float(np.sum(rewards)), stock_reward=float(np.sum(stock_rewards)) if stock_rewards else None,
        progress_m=float(ego[-1, 0] - ego[0, 0]),
        route_m=float(base.config["speed_limit"] * job.duration),
        mean_speed=float(np.mean(speeds)), traffic_speed=float(np.mean(traffic)),
        comfort_fraction=float(comfort_fraction(ego, POLICY_DT)),
        extra={"steps": len(speeds), "time_s": float(info["time"]), "wall_s": time.perf_counter() - start,
               "lane_changes": count_lane_changes(lanes), **({"shift": job.shift} if job.shift else {})},
    )



def _record_dict(record: EpisodeRecord) -> dict[str, Any]:
    out = asdict(record)
    out["failure"] = record.failure  # derived, stored so a reader of metrics.json needs no rule of its own
    out["infractions"] = dict(record.infractions)
    out["extra"] = {k: round(v, 4) if isinstance(v, float) else v for k, v in record.extra.items()}
    return out
