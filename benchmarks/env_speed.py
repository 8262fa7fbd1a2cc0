"""Stock vs exact-fast simulation speed, side by side in one process, same seeds and same actions.

Two measurements per scenario, each repeated in alternating stock/fast blocks (so drift in machine load hits
both), reported as medians over repeats:

* ``env``: ``env.step`` throughput [policy steps/s], observation and reward included;
* ``sim``: ``road.act(); road.step(dt)`` throughput [simulation substeps/s], observation excluded.

Scenarios default to ``focalad_rl.envs.SUITE_IDS`` (toggled with ``config={"fast_simulation": bool}``) when that
exists, else stock ``highway-v0``, ``highway-fast-v0``, ``merge-v0`` (made fast by ``enable_fast_simulation``).
The per-episode rewards of both runs are compared, so a speed-up never hides a divergence.

    .venv/bin/python benchmarks/env_speed.py                   # suite ids if available
    .venv/bin/python benchmarks/env_speed.py --stock --json    # stock highway-env ids, JSON lines
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
import warnings
from collections.abc import Callable

import gymnasium as gym
import highway_env  # noqa: F401  (registers the stock ids)

from focalad_rl.envs.fast import enable_fast_simulation

STOCK_IDS = ("highway-v0", "highway-fast-v0", "merge-v0")


def scenario_ids(force_stock: bool) -> tuple[tuple[str, ...], str]:
    """The ids to benchmark and where they came from ("suite" or "stock")."""
    if not force_stock:
        try:
            import focalad_rl.envs as suite

            if getattr(suite, "SUITE_IDS", None):
                return tuple(suite.SUITE_IDS), "suite"
        except ImportError:
            pass
    return STOCK_IDS, "stock"


def make_env(env_id: str, source: str, fast: bool) -> tuple[gym.Env, Callable[[gym.Env], None]]:
    """An env and the hook to run after each reset (stock envs are converted then; reset rebuilds the road)."""
    if source == "suite":  # the privileged expert drives: whole-length episodes in realistic traffic
        return gym.make(env_id, config={"fast_simulation": fast, "ego_driver": "expert"}), lambda env: None
    hook = (lambda env: enable_fast_simulation(env.unwrapped.road)) if fast else (lambda env: None)
    return gym.make(env_id), hook


def run_env_block(env, after_reset, seeds, max_steps: int) -> tuple[float, list[float]]:
    """Time ``env.step`` over one episode per seed; returns (steps/s, per-episode reward sums)."""
    steps, elapsed, returns = 0, 0.0, []
    for seed in seeds:
        env.reset(seed=seed)
        after_reset(env)
        env.action_space.seed(seed)  # the same action sequence for stock and fast
        total, done, episode_steps = 0.0, False, 0
        while not done and episode_steps < max_steps:
            action = env.action_space.sample()
            start = time.perf_counter()
            _, reward, terminated, truncated, _ = env.step(action)
            elapsed += time.perf_counter() - start
            total += float(reward)
            done, episode_steps = terminated or truncated, episode_steps + 1
        steps += episode_steps
        returns.append(total)
    return steps / elapsed, returns


def run_sim_block(env, after_reset, seeds, substeps: int) -> tuple[float, list[float]]:
    """Time bare ``road.act(); road.step(dt)`` loops; returns (substeps/s, final ego x per seed)."""
    elapsed, finals = 0.0, []
    for seed in seeds:
        env.reset(seed=seed)
        after_reset(env)
        road, dt = env.unwrapped.road, 1.0 / env.unwrapped.config["simulation_frequency"]
        start = time.perf_counter()
        for _ in range(substeps):
            road.act()
            road.step(dt)
        elapsed += time.perf_counter() - start
        finals.append(float(env.unwrapped.vehicle.position[0]))
    return substeps * len(seeds) / elapsed, finals


def benchmark(env_id: str, source: str, args) -> dict:
    """Alternating stock/fast blocks for one scenario; medians of rates and of per-repeat ratios."""
    envs = {fast: make_env(env_id, source, fast) for fast in (False, True)}
    seeds = [args.seed + i for i in range(args.episodes)]
    result = {"env_id": env_id, "source": source, "identical": True}
    for kind, block, size in (("env", run_env_block, args.max_steps), ("sim", run_sim_block, args.substeps)):
        if kind in args.skip:
            continue
        rates = {False: [], True: []}
        for repeat in range(args.repeats):
            outcomes = {}
            for fast in ((False, True) if repeat % 2 == 0 else (True, False)):
                rate, outcomes[fast] = block(*envs[fast], seeds, size)
                rates[fast].append(rate)
            result["identical"] &= outcomes[False] == outcomes[True]
        ratios = [f / s for s, f in zip(rates[False], rates[True])]
        result.update(
            {
                f"{kind}_stock_per_s": statistics.median(rates[False]),
                f"{kind}_fast_per_s": statistics.median(rates[True]),
                f"{kind}_ratio": statistics.median(ratios),
            }
        )
    for env, _ in envs.values():
        env.close()
    return result


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env-ids", nargs="*", help="override the scenario ids")
    parser.add_argument("--stock", action="store_true", help="benchmark the stock highway-env ids")
    parser.add_argument("--episodes", type=int, default=2, help="episodes (seeds) per block")
    parser.add_argument("--repeats", type=int, default=3, help="alternating stock/fast repeats")
    parser.add_argument("--max-steps", type=int, default=20, help="policy steps per episode at most")
    parser.add_argument("--substeps", type=int, default=45, help="substeps per episode in the sim measurement")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--skip", nargs="*", default=[], choices=["env", "sim"])
    parser.add_argument("--json", action="store_true", help="one JSON line per scenario plus a summary line")
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore", category=DeprecationWarning)

    ids, source = scenario_ids(args.stock)
    if args.env_ids:
        ids = tuple(args.env_ids)
        source = "stock" if all(i in gym.registry and not i.startswith("focalad/") for i in ids) else source
    if not args.json:
        print(f"scenarios from {source}: {', '.join(ids)}")
    load_before = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    results = []
    for env_id in ids:
        result = benchmark(env_id, source, args)
        results.append(result)
        if args.json:
            print(json.dumps(result), flush=True)
        else:
            parts = [
                f"{kind}: stock {result[f'{kind}_stock_per_s']:8.2f}/s  fast {result[f'{kind}_fast_per_s']:8.2f}/s"
                f"  x{result[f'{kind}_ratio']:.2f}"
                for kind in ("env", "sim")
                if f"{kind}_ratio" in result
            ]
            print(f"{env_id:24s} " + " | ".join(parts) + f" | identical={result['identical']}", flush=True)
    summary = {"summary": True, "source": source, "identical": all(r["identical"] for r in results)}
    # how busy the machine was (1-minute load average before and after, and its CPU count): a ratio measured
    # side by side survives other jobs, absolute steps/s do not
    summary["machine"] = {
        "cpus": os.cpu_count(),
        "load_1min_before": load_before,
        "load_1min_after": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
    }
    for kind in ("env", "sim"):
        ratios = [r[f"{kind}_ratio"] for r in results if f"{kind}_ratio" in r]
        if ratios:
            summary[f"{kind}_ratio_geomean"] = statistics.geometric_mean(ratios)
            summary[f"{kind}_ratio_min"] = min(ratios)
    print(json.dumps(summary) if args.json else f"summary: {summary}")
    return summary


if __name__ == "__main__":
    main()
