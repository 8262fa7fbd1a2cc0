"""Roll out the privileged expert and write the dataset (shards + manifest); ``focalad-rl collect`` runs it.

For each split (``nominal-train``, ``nominal-val``, ``adversarial-val``; see ``data/config.py``) the episodes
run in a spawn-context process pool (``workers``; 1 = in this process). Results come back in job order, so the
dataset is identical for any number of workers. Crashed episodes are dropped from a split with
``survived_only`` but still listed in the manifest (``kept: false``). Output: the run directory is the dataset
root (``manifest.json``, ``<split>/shard-XXXXX/``), plus ``metrics.json`` with counts and wall times::

    focalad-rl collect --out data/expert
    focalad-rl collect --out /tmp/tiny --set nominal_train.episodes=4 --set workers=1
"""

from __future__ import annotations

import multiprocessing
import sys
import time
from collections.abc import Iterator
from pathlib import Path

from tqdm import tqdm

from focalad_rl import scene as S
from focalad_rl.config import to_dict
from focalad_rl.data import samples as samples_mod
from focalad_rl.data.config import CollectConfig, check_collect_config, sample_steps, split_configs
from focalad_rl.data.rollout import EpisodeJob, EpisodeResult, collect_episode, env_config
from focalad_rl.data.shards import MANIFEST, DatasetError, ShardWriter, remove_stale_temp, write_manifest


def plan_jobs(config: CollectConfig) -> list[EpisodeJob]:
    """Every episode of every split, in collection order (a pure function of the config)."""
    check_collect_config(config)
    steps = sample_steps(config.episode_duration)
    jobs = []
    for name, split in split_configs(config).items():
        for i in range(split.episodes):
            jobs.append(EpisodeJob(split=name, episode=i, seed=split.seed_offset + i,
                                   scenario=split.scenarios[i % len(split.scenarios)],
                                   difficulty=split.difficulty, duration=config.episode_duration, steps=steps,
                                   expert_lapse_rate=split.expert_lapse_rate, env=dict(config.env)))
    return jobs


def _results(jobs: list[EpisodeJob], workers: int) -> Iterator[EpisodeResult]:
    if workers == 1 or len(jobs) <= 1:
        yield from map(collect_episode, jobs)
        return
    # spawn: a forked worker would inherit torch's threads and the parent's half-built envs
    context = multiprocessing.get_context("spawn")
    with context.Pool(processes=min(workers, len(jobs))) as pool:
        yield from pool.imap(collect_episode, jobs, chunksize=1)


def collect(config: CollectConfig, root: str | Path) -> dict:
    """Collect every split of ``config`` into ``root``; return the manifest's ``splits`` plus wall times.

    Raises:
        DatasetError: ``root`` already holds a dataset, or shards of an interrupted collection.
    """
    root = Path(root)
    if (root / MANIFEST).exists():
        raise DatasetError(f"{root / MANIFEST}: a dataset already exists here; collect into a new directory")
    remove_stale_temp(root)
    jobs = plan_jobs(config)
    leftovers = sorted(p for name in split_configs(config) for p in (root / name).glob("shard-*"))
    if leftovers:
        raise DatasetError(f"{leftovers[0]}: shard of an unfinished collection (no manifest); delete "
                           f"{root} or collect into a new directory")
    splits = {name: {"num_samples": 0, "num_episodes": 0, "seeds": [], "scenarios": list(split.scenarios),
                     "difficulty": split.difficulty, "survived_only": split.survived_only, "episodes": [],
                     "shards": []}
              for name, split in split_configs(config).items()}
    keep_crashed = {name: not split.survived_only for name, split in split_configs(config).items()}
    writers = {name: ShardWriter(root, name, config.shard_size) for name in splits}
    start = time.perf_counter()
    bar = _progress(len(jobs), config.progress)
    for result in _results(jobs, config.workers):
        name, summary = result.job.split, dict(result.summary)
        kept = summary["survived"] or keep_crashed[name]
        summary["kept"] = bool(kept)
        entry = splits[name]
        entry["seeds"].append(result.job.seed)
        entry["episodes"].append(summary)
        if kept:
            writers[name].add_episode(result.job.episode, result.samples)
            entry["num_episodes"] += 1
            entry["num_samples"] += summary["num_samples"]
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"{name} ep {result.job.episode}")
    if bar is not None:
        bar.close()
    for name, writer in writers.items():
        writer.flush()
        splits[name]["shards"] = writer.shards
    elapsed = time.perf_counter() - start
    base_env = env_config(jobs[0]) if jobs else {}
    base_env.pop("difficulty", None)  # per split; recorded there
    write_manifest(root, config=to_dict(config), env_config=base_env, criticality=criticality_constants(),
                   splits=splits)
    return {"splits": splits, "wall_s": elapsed, "episodes": len(jobs)}


def criticality_constants() -> dict:
    """The label's definition, as recorded in the manifest."""
    return {"formula": "max_t max(0, 1 - hypot(gap_long / (time_gap_s * max(v_ego, min_speed)), gap_lat / "
                       "lateral_m)) over frames t_k .. t_k + 6 s where agent and ego are both valid; gaps "
                       "between axis-aligned boxes in the decision-time ego frame, v_ego at t_k",
            "time_gap_s": samples_mod.CRITICAL_TIME_GAP, "min_speed": samples_mod.CRITICAL_MIN_SPEED,
            "lateral_m": samples_mod.CRITICAL_LATERAL,
            "horizon_steps": S.MOTION_STEPS}


def _progress(total: int, enabled: bool):
    if not enabled:
        return None
    return tqdm(total=total, desc="collect", unit="ep", file=sys.stderr, dynamic_ncols=True)


__all__ = ["collect", "criticality_constants", "plan_jobs"]
