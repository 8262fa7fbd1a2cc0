"""Collection throughput with 1 and 2 workers, side by side in one run, for the multi-process and Ray backends.

Weak scaling: every worker steps ``--envs-per-worker`` envs of the adversarial mixture and runs its own copy of
the policy, the FocalAD actor of ``--init`` (``collection_policy(make_actor_critic(...))``, as in
``focalad-rl finetune``; sampling, not argmax). Each measurement builds the collector through ``algos/collectors.py``, collects one warm-up batch
(worker start-up, reported as ``startup_s``), then times ``--batches`` batches of ``--steps`` decisions per env,
calling ``update_policy_weights_()`` between batches as the training loop does; no PPO update is timed.
Configurations run interleaved ``--repeats`` times (load drift hits all alike); medians are reported.

    .venv/bin/python benchmarks/collect_scaling.py --repeats 3
    .venv/bin/python benchmarks/collect_scaling.py --backends single,multisync   # no Ray

Prints one JSON line per (backend, workers) and a final summary line with ``ratio_<backend>`` = frames/s with
2 workers / frames/s with 1 worker (ideal: 2 on a machine with 2 free cores).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import time

import torch
from _common import repo_path


def measure(backend: str, workers: int, envs_per_worker: int, steps: int, batches: int, init: str) -> dict:
    """One collector run: {"startup_s", "frames_per_s", "frames"} (frames/s over the timed batches only)."""
    from focalad_rl.algos.actor import collection_policy, make_actor_critic
    from focalad_rl.algos.collectors import make_collector
    from focalad_rl.algos.finetune_env import env_factories
    from focalad_rl.algos.ppo_config import PPOConfig
    from focalad_rl.checkpoint import load_checkpoint

    model, _, _ = load_checkpoint(init)
    policy = collection_policy(make_actor_critic(model))
    envs = workers * envs_per_worker
    frames_per_batch = envs * steps
    ppo = PPOConfig(collector=backend, num_envs=envs, num_workers=workers, frames_per_batch=frames_per_batch,
                    minibatch_size=frames_per_batch, total_frames=frames_per_batch * (batches + 1))
    factories = env_factories("focalad/adversarial-v0", {"difficulty": 0.5, "duration": 15.0}, envs,
                              curriculum=None, frames_done=0, total_frames=ppo.total_frames)
    started = time.perf_counter()
    collector = make_collector(ppo, factories, policy, total_frames=ppo.total_frames, seed=0,
                               device=torch.device("cpu"))
    try:
        batches_iter = iter(collector)
        next(batches_iter)  # warm-up: workers spawned, envs reset, first inference done
        startup = time.perf_counter() - started
        collector.update_policy_weights_()
        timed, frames = time.perf_counter(), 0
        for batch in batches_iter:
            frames += batch.numel()
            collector.update_policy_weights_()
        elapsed = time.perf_counter() - timed
    finally:
        collector.shutdown()
    return {"startup_s": startup, "frames_per_s": frames / elapsed, "frames": frames}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backends", default="multisync,ray", help="comma-separated: single, multisync, ray")
    parser.add_argument("--envs-per-worker", type=int, default=1)
    parser.add_argument("--steps", type=int, default=64, help="decisions per env per batch")
    parser.add_argument("--batches", type=int, default=3, help="timed batches per measurement")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--init", default="pretrained/focalad-highway")
    args = parser.parse_args()
    args.init = repo_path(args.init)  # the shipped checkpoint from any working directory
    torch.set_num_threads(1)  # the driver only waits; leave the cores to the workers

    backends = [b for b in args.backends.split(",") if b]
    if "ray" in backends:
        if importlib.util.find_spec("ray") is None:
            print(json.dumps({"skipped": "ray", "reason": "not installed (pip install -e .[distributed])"}))
            backends.remove("ray")
        else:
            import ray

            ray.init(address="local", num_cpus=2, include_dashboard=False)  # one Ray for all runs: start not timed
    configs = [(backend, workers) for backend in backends for workers in (1, 2)]
    runs: dict[tuple[str, int], list[dict]] = {c: [] for c in configs}
    for _ in range(args.repeats):  # interleaved, so load drift on the shared machine hits every config
        for backend, workers in configs:
            runs[(backend, workers)].append(
                measure(backend, workers, args.envs_per_worker, args.steps, args.batches, args.init))

    medians = {}
    for (backend, workers), results in runs.items():
        medians[(backend, workers)] = statistics.median(r["frames_per_s"] for r in results)
        print(json.dumps({"backend": backend, "workers": workers, "envs": workers * args.envs_per_worker,
                          "frames_per_s": medians[(backend, workers)],
                          "startup_s": statistics.median(r["startup_s"] for r in results),
                          "repeats": [r["frames_per_s"] for r in results],
                          "frames_timed": results[0]["frames"], "policy": f"FocalAD actor ({args.init})"}))
    print(json.dumps({"summary": True, **{f"ratio_{b}": medians[(b, 2)] / medians[(b, 1)] for b in backends},
                      "ratio": "frames/s with 2 workers / with 1 worker", "ideal": 2.0,
                      "repeats": args.repeats, "cpu_count": os.cpu_count()}))


if __name__ == "__main__":
    main()
