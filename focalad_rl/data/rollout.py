"""Expert episodes: roll out the privileged expert in one scenario and turn the episode into samples.

:func:`collect_episode` is the unit of work of ``focalad-rl collect`` and the function the spawn-context pool
runs, so it imports highway-env and the scenario suite itself (a spawned worker starts from a bare interpreter).
An episode is a pure function of its :class:`EpisodeJob`; each worker keeps one env per (scenario, config) and
reseeds it per episode.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import gymnasium as gym
import highway_env  # noqa: F401  (registers highway-env's own envs in a fresh worker)
import numpy as np

import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids)
from focalad_rl import scene as S
from focalad_rl.data.samples import episode_samples
from focalad_rl.envs.registry import SCENARIOS
from focalad_rl.envs.simple_plans import null_action

_ENVS: dict[tuple, object] = {}  # per-process env cache: building the road network is not free


@dataclass(frozen=True)
class EpisodeJob:
    """One episode to roll out: split, index within the split, seed, scenario name, difficulty, duration (s)."""

    split: str
    episode: int
    seed: int
    scenario: str
    difficulty: float
    duration: float
    steps: int  # leading decision steps that become samples
    expert_lapse_rate: float = 0.0  # lapses per s (env key expert_lapses.rate)
    env: dict[str, Any] = field(default_factory=dict)  # further env config (collect's env section), merged last


@dataclass
class EpisodeResult:
    """What a worker sends back: the samples (flat dict of numpy arrays, leading dim K) and a JSON summary."""

    job: EpisodeJob
    samples: dict[str, np.ndarray]
    summary: dict


def env_id(scenario: str) -> str:
    """The registered gymnasium id of a scenario name, e.g. ``cut-in`` → ``focalad/cut-in-v0``."""
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario '{scenario}' (known: {', '.join(SCENARIOS)})")
    return S.env_id(scenario)


def env_config(job: EpisodeJob) -> dict:
    """The env config of an expert episode (``fast_simulation`` left at the suite's default unless the env
    section sets it): collection's own keys, then the env section's."""
    config = {"ego_driver": "expert", "duration": float(job.duration), "difficulty": float(job.difficulty)}
    if job.expert_lapse_rate > 0:
        config["expert_lapses"] = {"rate": float(job.expert_lapse_rate)}
    return {**config, **job.env}


def _env(job: EpisodeJob):
    config = env_config(job)
    key = (job.scenario, repr(sorted(config.items())))  # repr: the lapse config is a (unhashable) dict
    if key not in _ENVS:
        _ENVS[key] = gym.make(env_id(job.scenario), config=config)
    return _ENVS[key]


def run_expert_episode(job: EpisodeJob) -> tuple[list[dict], list[np.ndarray], object, dict]:
    """Roll out one episode with the expert driving until it ends (crash, off-road or ``job.duration``).

    Returns:
        (observations per decision step, agent slot ids [N] per decision step, the EpisodeLog, summary dict
        with ``survived``, ``crashed``, ``decision_steps``, ``collisions``, ``adversary_id``, ``adversary_params``).
    """
    env = _env(job)
    obs, info = env.reset(seed=job.seed)
    observations, slot_ids = [obs], [np.array(info["agent_ids"], dtype=np.int64)]
    action = null_action()
    terminated = truncated = False
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = env.step(action)
        observations.append(obs)
        slot_ids.append(np.array(info["agent_ids"], dtype=np.int64))
    log = env.unwrapped.ground_truth
    if log.scenario != job.scenario:
        raise RuntimeError(f"env {env_id(job.scenario)} played scenario '{log.scenario}'")
    # survived = ran to the end of the episode; a crash or leaving the road terminates it early
    summary = {
        "survived": bool(truncated and not terminated and not info["crashed"]),
        "crashed": bool(info["crashed"]),
        "decision_steps": len(observations),
        "collisions": [{"time": float(c["time"]), "ids": [int(i) for i in c["ids"]]} for c in log.collisions],
        "adversary_id": int(log.adversary_id),
        "adversary_params": {k: float(v) for k, v in log.adversary_params.items()},
        "lapses": [dict(lapse) for lapse in log.lapses],
    }
    return observations, slot_ids, log, summary


def collect_episode(job: EpisodeJob) -> EpisodeResult:
    """Roll out ``job`` and build its samples (the pool's worker function)."""
    observations, slot_ids, log, summary = run_expert_episode(job)
    samples = episode_samples(observations, slot_ids, log, steps=job.steps,
                              scenario=SCENARIOS.index(job.scenario), seed=job.seed, episode=job.episode)
    # the env section is the same for every episode: the manifest's env_config records it once
    job_fields = {k: v for k, v in asdict(job).items() if k != "env"}
    summary = {**job_fields, **summary, "num_samples": int(samples["critical"].shape[0])}
    return EpisodeResult(job=job, samples=samples, summary=summary)
