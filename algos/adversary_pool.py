"""Online adversary pools for fine-tuning (CAT-style): mine against the policy being trained, every N iterations.

:class:`AdversaryPool` owns one pool file under the run directory (``<run>/pool/pool.json``, format in
``envs/pool_reader.py``). ``refresh(model, iteration)`` snapshots the current weights
(``<run>/pool/policy-<refresh>``), mines ``base_seeds`` fresh base episodes of each scenario at budget ``budget`` with
:func:`focalad_rl.evaluation.mining.mine` (the deterministic policy: argmax plan mode, mean refinement, the lookahead-expert
certificate), puts the certified failures first in the pool (kept up to ``max_entries``, newest first) and
rewrites the file atomically; every mixture env copy re-reads it at its next reset (``env_config()`` points the
envs at it). Base seeds come from the *training* mining range (700_000 …), refresh k taking the next block, so
pool episodes never share a seed with a held-out mined set or an evaluation episode.

Pool episodes replace a ``share`` of the adversarial episodes only: the curriculum's cap (adversarial share
<= 0.9) keeps >= 10 % of episodes nominal. The hook in the PPO loop is three lines (``algos/finetune.py``):
build the pool, refresh when ``due(iteration)``, log ``stats()``.
"""

from __future__ import annotations

import multiprocessing as mp
import shutil
import time
from dataclasses import dataclass
from multiprocessing.pool import Pool
from pathlib import Path
from typing import Any

import torch

from focalad_rl.checkpoint import save_checkpoint
from focalad_rl.config import ConfigError, param
from focalad_rl.envs.registry import ADVERSARIAL
from focalad_rl.evaluation.mining import SEED_RANGES, mine
from focalad_rl.evaluation.policies import FocalADPolicy
from focalad_rl.runs import write_json_atomic

POOL_FORMAT = {"format": "focalad-adversary-pool", "version": 1}


@dataclass
class PoolConfig:
    """``finetune`` section ``pool``: adversaries mined against the current policy during fine-tuning."""

    enabled: bool = param(False, doc="draw a share of the adversarial episodes from a pool mined on the fly")
    share: float = param(0.5, low=0.0, high=1.0,
                         doc="share of the adversarial episodes replayed from the pool (the rest drawn as usual)")
    refresh_every: int = param(5, low=1, doc="PPO iterations between pool refreshes (also one before the first)")
    base_seeds: int = param(2, low=1, high=10_000, doc="fresh base seeds per scenario and refresh")
    budget: int = param(4, low=1, high=256, doc="candidate draws per base episode (random search)")
    scenarios: list[str] = param(default_factory=lambda: list(ADVERSARIAL), choices=ADVERSARIAL,  # noqa: RUF009
                                 doc="adversarial scenarios mined (leave one out for a held-out type)")
    max_entries: int = param(64, low=1, doc="pool size: newest certified failures first")
    workers: int = param(1, low=1, high=64, doc="mining processes (1: in the training process)")
    background: bool = param(False, doc="refresh in a spawned process while training goes on, off the critical "
                                        "path (the pool then lags by the refresh's duration; a refresh due while "
                                        "the last is still mining waits for it, and the wait is logged as "
                                        "pool_blocking_s); false: training waits for each refresh")


class AdversaryPool:
    """The pool file of one fine-tuning run and its refreshes."""

    def __init__(self, config: PoolConfig, directory: str | Path, duration: float, env_id: str):
        if env_id != "focalad/adversarial-v0":
            raise ConfigError(f"finetune: pool.enabled needs env_id focalad/adversarial-v0 (the mixture), got "
                              f"{env_id}")
        self.config = config
        self.directory = Path(directory)
        self.path = self.directory / "pool.json"
        self.duration = float(duration)
        self.entries: list[dict[str, Any]] = []
        self.refreshes: list[dict[str, Any]] = []
        self._executor: Pool | None = None
        self._pending = None  # (future, iteration, start time, blocking seconds) of a background refresh

    def env_config(self) -> dict[str, Any]:
        """The env config keys that point the mixture envs at this pool."""
        return {"adversary_pool": {"file": str(self.path.resolve()), "share": float(self.config.share)}}

    def due(self, iteration: int) -> bool:
        return iteration % self.config.refresh_every == 0

    def base_seeds(self, refresh: int) -> list[int]:
        """Refresh ``refresh``'s base seeds: the next unused block of the training mining range (wrapping)."""
        low, high = SEED_RANGES["training"]
        n = self.config.base_seeds
        start = low + (refresh * n) % (high - low - n)
        return list(range(start, start + n))

    def refresh(self, model, iteration: int, extra_modules: dict | None = None, meta: dict | None = None
                ) -> dict[str, Any]:
        """Mine against ``model``'s current weights (with ``extra_modules``, e.g. the fine-tuned refinement head,
        and the ``meta`` that rebuilds them), update and rewrite the pool; returns this refresh's stats."""
        start = time.perf_counter()
        snapshot = self._snapshot(model, iteration, extra_modules, meta)
        result = mine_snapshot(snapshot, self.config.scenarios, self.base_seeds(len(self.refreshes)),
                               self.config.budget, self.duration, self.config.workers, torch.get_num_threads())
        return self._integrate(result, iteration, time.perf_counter() - start, time.perf_counter() - start)

    def refresh_in_background(self, model, iteration: int, extra_modules: dict | None = None,
                              meta: dict | None = None) -> None:
        """Snapshot the weights now and mine them in a spawned process (after the previous refresh, waited for if
        it is still mining); :meth:`poll` folds a finished one into the pool."""
        self.poll(wait=True)
        if self._executor is None:  # spawn: a fork of a process running torch threads can deadlock
            self._executor = mp.get_context("spawn").Pool(processes=1)
        start = time.perf_counter()
        snapshot = self._snapshot(model, iteration, extra_modules, meta)
        future = self._executor.apply_async(mine_snapshot, (snapshot, self.config.scenarios,
                                                            self.base_seeds(len(self.refreshes)), self.config.budget,
                                                            self.duration, self.config.workers, 1))
        self._pending = (future, iteration, start, time.perf_counter() - start)

    def poll(self, wait: bool = False) -> dict[str, Any] | None:
        """Fold a finished background refresh into the pool (``wait``: block until it finishes); its stats or
        None."""
        if self._pending is None:
            return None
        future, iteration, start, blocking = self._pending
        if not (wait or future.ready()):
            return None
        self._pending = None
        waiting = time.perf_counter()
        result = future.get()  # a worker's exception surfaces here, in the training process
        blocking += time.perf_counter() - waiting
        return self._integrate(result, iteration, time.perf_counter() - start, blocking)

    def close(self) -> None:
        """Stop the background worker; a refresh in flight is abandoned and its process ended, so a stopped run
        exits at once instead of waiting for the mining to finish."""
        if self._executor is not None:
            self._executor.terminate()
            self._executor.join()
            self._executor = None
        self._pending = None

    def _snapshot(self, model, iteration: int, extra_modules: dict | None, meta: dict | None) -> Path:
        """The current weights under ``<run>/pool/policy-<refresh>`` (one per refresh: a background miner reads
        its own); older snapshots are removed."""
        refresh = len(self.refreshes) + int(self._pending is not None)
        for old in self.directory.glob("policy-*"):
            if old.name != f"policy-{refresh - 1}":
                shutil.rmtree(old, ignore_errors=True)
        return save_checkpoint(self.directory / f"policy-{refresh}", model,
                               meta={**(meta or {}), "pool_iteration": iteration}, extra_modules=extra_modules)

    def _integrate(self, result: dict[str, Any], iteration: int, wall: float, blocking: float) -> dict[str, Any]:
        refresh = len(self.refreshes)
        found = [{"scenario": b["scenario"], "seed": b["seed"], "adversary": d["adversary"]}
                 for b in result["bases"] for d in b["draws"] if d["kept"]]
        self.entries = (found + self.entries)[:self.config.max_entries]
        write_json_atomic(self.path, {**POOL_FORMAT, "refresh": refresh, "iteration": iteration,
                                      "entries": self.entries})
        stats = {"refresh": refresh, "iteration": iteration, "found": len(found),
                 "bases": len(result["bases"]), "pool_size": len(self.entries),
                 "asr": result["asr"]["pooled"]["rate"], "wall_s": wall, "blocking_s": blocking}
        self.refreshes.append(stats)
        return stats

    def stats(self) -> dict[str, float]:
        """Scalars for the training log: pool size, the last refresh's attack success rate and time."""
        if not self.refreshes:
            return {}
        last = self.refreshes[-1]
        return {"pool_size": float(last["pool_size"]), "pool_asr": float(last["asr"]),
                "pool_refresh_s": float(last["wall_s"]), "pool_blocking_s": float(last["blocking_s"])}


def mine_snapshot(snapshot: Path, scenarios, seeds, budget: int, duration: float, workers: int, threads: int
                  ) -> dict[str, Any]:
    """Mine the policy saved at ``snapshot`` (the worker function of a background refresh; also the in-process
    one): :func:`focalad_rl.evaluation.mining.mine` with the deterministic policy and its certificate."""
    policy = FocalADPolicy(snapshot, name="current", threads=threads)
    return mine(policy, scenarios, seeds, budget, duration, workers)
