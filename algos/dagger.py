"""On-policy imitation (DAgger, Ross et al. 2011) with the lookahead expert as the labeller.

``focalad-rl dagger`` (focalad_rl/commands/dagger.py) runs :func:`dagger`.

Each round: the current planner drives ``episodes_per_round`` nominal episodes (seeds in the training range);
at every decision the :class:`~focalad_rl.envs.lookahead.LookaheadExpert` says what it would do from exactly
that state (its 3 s path in a bit-identical copy of the simulator), and that path replaces the logged ego
future as the plan label. Agents' futures and criticality come from the episode's own log, as in collection.
The new samples become split ``dagger-r<N>`` of a dataset under the run directory; the planner is then trained
on the offline data plus every round so far (``pretrain.extra_train``), starting from the previous round's
weights. The imitation data stays nominal traffic: the adversarial types remain held out for fine-tuning::

    focalad-rl dagger --set init=runs/pretrain/x/checkpoints/last --set pretrain.data=data/highway-lapses \\
        --set rounds=3 --set episodes_per_round=100 --out runs/dagger/x

Resumable: a finished round (its split in the manifest and its checkpoint) is skipped on a rerun with the same
``--out``; progress is printed per round. Output: ``rounds/r<N>/`` (each a pretraining run), ``data/`` (the
relabelled splits), ``checkpoints/last`` (a copy of the last round's weights) and ``metrics.json``.

``env`` is further env config of the rollouts (reward weights, detection_noise, …), as finetune's env section;
the keys DAgger sets itself (:data:`OWN_ENV_KEYS`) are refused there. The manifest's ``env_config`` records it.
"""

from __future__ import annotations

import json
import multiprocessing
import shutil
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import highway_env  # noqa: F401  (a spawned worker imports this module, and needs highway-env's registry)
import numpy as np

import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids, in spawned workers too)
from focalad_rl import scene as S
from focalad_rl.algos.pretrain import PretrainConfig, pretrain
from focalad_rl.config import ConfigError, param, to_dict
from focalad_rl.data.config import sample_steps
from focalad_rl.data.samples import episode_samples
from focalad_rl.data.shards import MANIFEST, ShardWriter, write_manifest
from focalad_rl.envs.config import check_env_section
from focalad_rl.envs.lookahead import expert_future_poses
from focalad_rl.evaluation.policies import FocalADPolicy
from focalad_rl.runs import RunDir, make_run_dir

SEED_RANGE = (50_000, 100_000)  # inside the training range (0 … 99_999), above collection's nominal-train seeds
#: env keys DAgger sets itself: episode_duration, and the planner drives with the trajectory action
OWN_ENV_KEYS = ("duration", "ego_driver", "action")


@dataclass
class DaggerConfig:
    """``focalad-rl dagger``: rounds of relabelled on-policy rollouts, each followed by training."""

    init: str = param("", doc="checkpoint the first round rolls out (and trains from); required")
    rounds: int = param(3, low=1, high=100, doc="DAgger rounds")
    episodes_per_round: int = param(100, low=1, high=100_000, doc="nominal episodes the planner drives per round")
    episode_duration: float = param(21.0, low=7.0, high=300.0, doc="s per rollout (samples need 6 s of future)")
    seed_offset: int = param(SEED_RANGE[0], low=SEED_RANGE[0], high=SEED_RANGE[1] - 1,
                             doc="round r, episode i uses seed seed_offset + r * episodes_per_round + i")
    workers: int = param(2, low=1, high=64, doc="rollout processes (spawn pool)")
    env: dict[str, Any] = param(default_factory=dict,  # noqa: RUF009
                                doc="further env config of the rollouts (envs/config.py: reward weights, "
                                    "detection_noise, …), as finetune's env section; duration is "
                                    "episode_duration, ego_driver and action are the planner's")
    pretrain: PretrainConfig = field(default_factory=PretrainConfig)

    def __post_init__(self) -> None:
        # the env layer's validator (ConfigError): a typo fails before any model loads or episode runs
        check_env_section(self.env, OWN_ENV_KEYS, "dagger")


@dataclass(frozen=True)
class RelabelJob:
    checkpoint: str
    seed: int
    episode: int
    duration: float
    steps: int
    env: dict[str, Any] = field(default_factory=dict)  # further env config (the env section), merged last


_POLICY: dict[str, object] = {}  # per-process planner cache: the pool ships paths, not weights


def relabel_episode(job: RelabelJob) -> tuple[dict[str, np.ndarray], dict]:
    """The planner drives one nominal episode; every decision is labelled with the lookahead expert's path.

    Returns (samples as in :func:`focalad_rl.data.samples.episode_samples`, with ``ego_future`` [K, 6, 3] and
    ``ego_future_valid`` [K, 6] replaced by the expert's path in the decision-time ego frame — invalid where the
    expert itself failed in the copy — and a summary dict).
    """
    policy = _POLICY.setdefault(job.checkpoint, FocalADPolicy(job.checkpoint))
    env = gym.make(S.env_id("nominal"), config={"duration": job.duration, **job.env})
    obs, info = env.reset(seed=job.seed)
    observations, slot_ids, labels = [obs], [np.array(info["agent_ids"], dtype=np.int64)], []
    terminated = truncated = False
    while not (terminated or truncated):
        ego = env.unwrapped.vehicle
        xy, heading, failed = expert_future_poses(env)
        plan_xy, plan_heading = S.world_to_ego(xy, heading, ego.position, ego.heading)
        labels.append((np.concatenate([plan_xy, plan_heading[:, None]], axis=1), failed))
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        observations.append(obs)
        slot_ids.append(np.array(info["agent_ids"], dtype=np.int64))
    samples = episode_samples(observations, slot_ids, env.unwrapped.ground_truth, steps=job.steps,
                              scenario=S.SCENARIOS.index("nominal"), seed=job.seed, episode=job.episode)
    steps = samples["meta/step"]
    keep = steps < len(labels)  # the terminal observation has no decision to label
    samples = {key: value[keep] for key, value in samples.items()}
    for i, k in enumerate(samples["meta/step"]):
        plan, failed = labels[int(k)]
        samples["ego_future"][i] = plan
        samples["ego_future_valid"][i] = not failed
    summary = {"seed": job.seed, "episode": job.episode, "survived": bool(truncated and not terminated),
               "crashed": bool(info["crashed"]), "decisions": len(labels), "num_samples": int(keep.sum()),
               "expert_failed": int(sum(failed for _, failed in labels))}
    return samples, summary


def _results(jobs: list[RelabelJob], workers: int):
    if workers == 1 or len(jobs) <= 1:
        yield from map(relabel_episode, jobs)
        return
    with multiprocessing.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
        yield from pool.imap(relabel_episode, jobs, chunksize=1)


def collect_round(config: DaggerConfig, checkpoint: str, round_index: int, data_root: Path) -> dict:
    """Roll out and relabel one round into split ``dagger-r<round_index>``; returns its manifest entry."""
    steps = sample_steps(config.episode_duration)
    first = config.seed_offset + round_index * config.episodes_per_round
    if first + config.episodes_per_round > SEED_RANGE[1]:
        raise ConfigError(f"dagger: round {round_index} would use seeds up to {first + config.episodes_per_round - 1}"
                          f", past the training range (< {SEED_RANGE[1]}); lower rounds or episodes_per_round")
    jobs = [RelabelJob(str(checkpoint), first + i, i, config.episode_duration, steps, dict(config.env))
            for i in range(config.episodes_per_round)]
    name = f"dagger-r{round_index}"
    writer = ShardWriter(data_root, name, 4096)
    entry = {"num_samples": 0, "num_episodes": 0, "seeds": [], "scenarios": ["nominal"], "difficulty": 0.0,
             "survived_only": False, "episodes": [], "shards": [], "labeller": "lookahead-expert",
             "driver": str(checkpoint)}
    for samples, summary in _results(jobs, config.workers):
        writer.add_episode(summary["episode"], samples)
        entry["seeds"].append(summary["seed"])
        entry["episodes"].append({**summary, "kept": True})
        entry["num_episodes"] += 1
        entry["num_samples"] += summary["num_samples"]
    writer.flush()
    entry["shards"] = writer.shards
    return entry


def read_json(path: Path) -> dict:
    return json.loads(Path(path).read_text())


def _finished_rounds(data_root: Path, rounds_dir: Path) -> dict[int, dict]:
    """Rounds whose split is in the manifest and whose training run finished (metrics.json written)."""
    manifest = data_root / MANIFEST
    splits = read_json(manifest)["splits"] if manifest.is_file() else {}
    done = {}
    for name, entry in splits.items():
        index = int(name.removeprefix("dagger-r"))
        if (rounds_dir / f"r{index}" / "metrics.json").is_file():
            done[index] = entry
    return done


def dagger(config: DaggerConfig, run_dir: RunDir) -> dict:
    """Run (or resume) the rounds; returns the metrics written to ``run_dir/metrics.json``."""
    if not config.init:
        raise ConfigError("dagger: set init=CHECKPOINT (the planner the first round rolls out)")
    data_root, rounds_dir = run_dir.root / "data", run_dir.root / "rounds"
    data_root.mkdir(parents=True, exist_ok=True)
    splits = _finished_rounds(data_root, rounds_dir)
    checkpoint, history = config.init, []
    for r in range(config.rounds):
        round_dir = rounds_dir / f"r{r}"
        if r in splits:
            print(f"dagger: round {r + 1}/{config.rounds} already done, skipped", file=sys.stderr)
            checkpoint = str(round_dir / "checkpoints" / "last")
            history.append(read_json(round_dir / "metrics.json").get("dagger", {}))
            continue
        start = time.perf_counter()
        print(f"dagger: round {r + 1}/{config.rounds}: {config.episodes_per_round} episodes driven by {checkpoint}",
              file=sys.stderr)
        entry = collect_round(config, checkpoint, r, data_root)
        splits[r] = entry
        write_manifest(data_root, config=to_dict(config), env_config={"scenario": "nominal", **config.env},
                       criticality={}, splits={f"dagger-r{i}": splits[i] for i in sorted(splits)})
        rolled = time.perf_counter() - start
        survived = sum(e["survived"] for e in entry["episodes"]) / max(len(entry["episodes"]), 1)
        print(f"dagger: round {r + 1}: {entry['num_samples']} samples, the planner survived {100 * survived:.0f}% "
              f"({rolled:.0f} s); training", file=sys.stderr)
        if round_dir.exists():  # a round interrupted while training starts its training again
            shutil.rmtree(round_dir)
        train_config = replace(config.pretrain, init=checkpoint,
                               extra_train=[*config.pretrain.extra_train,
                                            *(f"{data_root}:dagger-r{i}" for i in sorted(splits))])
        round_run = make_run_dir("pretrain", out=round_dir)
        round_run.save_config(train_config)
        stats = {"round": r, "driver": checkpoint, "samples": entry["num_samples"],
                 "driver_survival": survived, "rollout_s": round(rolled, 1)}
        metrics = pretrain(train_config, round_run)
        round_run.write_metrics({**metrics, "dagger": stats})
        history.append(stats)
        checkpoint = str(round_dir / "checkpoints" / "last")
    last = run_dir.checkpoints / "last"
    if last.exists():
        shutil.rmtree(last)
    shutil.copytree(checkpoint, last)
    metrics = {"rounds": history, "checkpoint": str(last), "data": str(data_root)}
    run_dir.write_metrics(metrics)
    return metrics


