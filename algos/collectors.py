"""PPO's rollout collectors: one constructor, three torchrl backends chosen by ``ppo.collector``.

=============  ==========================  ===============================================================
ppo.collector  torchrl class               where the envs and the policy run
=============  ==========================  ===============================================================
single         ``Collector``               this process: a ``SerialEnv`` of num_envs, the learner's policy
multisync      ``MultiSyncCollector``      num_workers spawned processes, each a ``SerialEnv`` of
                                           num_envs / num_workers envs and its own policy copy
ray            ``RayCollector`` (sync)     num_workers Ray actors (a local Ray or a cluster), same split
=============  ==========================  ===============================================================

Every backend yields batches of shape [num_envs, frames_per_batch / num_envs] (envs in the order of
``env_factories``, time last), so the training loop is the same for all: ``for batch in collector``, update,
``collector.update_policy_weights_()`` (changes nothing for ``single``, which acts with the learner's own module;
about 5 ms with the full FocalAD), and ``collector.shutdown()``. Each env carries its own slice of the curriculum, so the schedule does not depend on the
backend; rollouts are not bit-identical across backends (workers are seeded ``seed + worker``).

Ray is an optional extra (``pip install -e .[distributed]``); docs/scaling.md says how to join a cluster.
"""

from __future__ import annotations

import importlib.util
import math
import os

import torch
from torchrl.collectors import BaseCollector, Collector, MultiSyncCollector
from torchrl.weight_update import SharedMemWeightSyncScheme

from focalad_rl.algos.finetune_env import FinetuneEnvFactory, split_among_workers
from focalad_rl.algos.ppo_config import PPOConfig
from focalad_rl.config import ConfigError


def make_collector(ppo: PPOConfig, factories: list[FinetuneEnvFactory], policy, *, total_frames: int,
                   seed: int, device: torch.device) -> BaseCollector:
    """The ``ppo.collector`` backend over ``factories`` (one per env), acting with ``policy``.

    Args:
        total_frames: frames this collector yields before it stops (the run's remaining frames).
        seed: env seed; worker ``w`` of multisync/ray gets ``seed + w``.
        device: the learner's device; collected batches arrive on it.
    """
    common = {"frames_per_batch": ppo.frames_per_batch, "total_frames": total_frames}
    if ppo.collector == "single":
        env = split_among_workers(factories, 1, seed)[0]()
        return Collector(env, policy, device=device, auto_register_policy_transforms=False, **common)
    workers = split_among_workers(factories, ppo.num_workers, seed)
    if ppo.collector == "multisync":
        # atomic: workers keep a private copy, so an optimizer step reaches them only via update_policy_weights_
        sync = {"policy": SharedMemWeightSyncScheme(atomic=True)}
        return MultiSyncCollector(workers, policy, device=device, cat_results=0,  # [W·k, T], not [W, k, T]
                                  weight_sync_schemes=sync, use_buffers=True,  # static specs: preallocate
                                  num_threads=torch.get_num_threads(),  # keep the learner's threads
                                  auto_register_policy_transforms=False, **common)
    if ppo.collector == "ray":
        return _ray_collector(ppo, workers, policy, device, common)
    raise ConfigError(f"ppo.collector={ppo.collector!r} is not one of single, multisync, ray")


def _ray_collector(ppo: PPOConfig, workers, policy, device: torch.device, common: dict) -> BaseCollector:
    """``RayCollector`` with one actor per worker, joining ``ppo.ray_address`` or starting a local Ray."""
    if importlib.util.find_spec("ray") is None:
        raise ConfigError("ppo.collector=ray needs Ray, which is not installed: pip install -e .[distributed]")
    if device.type == "cuda" and ppo.ray_num_gpus == 0:  # a CPU-only actor cannot unpickle CUDA weights
        raise ConfigError("ppo.collector=ray on device=cuda needs ppo.ray_num_gpus > 0 (GPUs per worker); "
                          "or train with --device cpu")
    from torchrl._comm.ray_runtime import _RayRuntimeLease
    from torchrl.collectors.distributed import RayCollector

    if ppo.ray_address is None:  # "local" starts a fresh Ray even if one already runs on this machine
        need = math.ceil(ppo.num_workers * ppo.ray_num_cpus)
        ray_init = {"address": "local", "num_cpus": max(os.cpu_count() or 1, need), "include_dashboard": False}
    else:
        ray_init = {"address": ppo.ray_address}
    remote = {"num_cpus": ppo.ray_num_cpus, "num_gpus": ppo.ray_num_gpus or None}
    if os.environ.get("PYTHONPATH"):  # actors of a running cluster do not inherit the driver's environment
        remote["runtime_env"] = {"env_vars": {"PYTHONPATH": os.environ["PYTHONPATH"]}}
    # torchrl's own Ray lease: Ray starts here (or is joined) and stops with the collector if it started here
    lease = _RayRuntimeLease.acquire(ray_init)
    try:
        _check_ray_resources(ppo)
        collector = RayCollector(workers, policy, collector_class=RayWorkerCollector, sync=True, device=device,
                                 collector_kwargs={"auto_register_policy_transforms": False},
                                 ray_init_config=ray_init, remote_configs=remote, postproc=_merge_workers,
                                 **common)
    finally:
        lease.release()  # the collector holds its own lease from here on
    collector.update_policy_weights_(policy)  # binds the learner's weights to the actors' sync scheme
    return collector


def _check_ray_resources(ppo: PPOConfig) -> None:
    """Fail at once, not hang: Ray would wait forever for actors the cluster has no room for."""
    import ray

    have = ray.cluster_resources()
    for resource, per_worker in (("CPU", ppo.ray_num_cpus), ("GPU", ppo.ray_num_gpus)):
        need = ppo.num_workers * per_worker
        if need > have.get(resource, 0.0) + 1e-9:
            key = f"ppo.ray_num_{resource.lower()}s"
            raise ConfigError(f"ppo.collector=ray: {ppo.num_workers} workers x {key}={per_worker:g} need {need:g} "
                              f"{resource}s, the Ray cluster has {have.get(resource, 0.0):g}; lower "
                              f"ppo.num_workers or {key}, or add nodes")


class RayWorkerCollector(Collector):
    """torchrl's ``Collector`` with a one-line repr: Ray prefixes a worker's log lines with the actor's repr."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


def _merge_workers(batch):
    """[workers, envs per worker, T] → [num_envs, T]: the shape the single-process collector yields."""
    return batch.reshape(-1, batch.shape[-1])

