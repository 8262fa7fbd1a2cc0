"""Do the adversaries bite, and can a careful driver survive them?

For every adversarial scenario, over the same held-out seeds: the failure rate (any ending but the time limit:
collision, off-road, other) and the collision rate of a constant-velocity lane-keeping ego (should be high: the
adversary bites), of the rule-based IDM planner (observation only) and of the privileged expert (should be low:
the scenario is solvable), with 95% Wilson intervals, plus the per-episode records.

    python benchmarks/scenario_bite.py --seeds 50 --out experiments/shipped_results/results/scenario_bite.json

Prints one JSON line per scenario and a summary line; ``--out`` keeps the raw per-episode records.
Targets (on failures): constant velocity fails >= 50% of cut-in and sudden-brake episodes; the
expert fails <= 10% of every adversarial scenario's episodes.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time
from pathlib import Path

SCENARIOS = ("cut-in", "sudden-brake", "tailgate", "blind-spot", "merge")
SEED_BASE = 900_000  # disjoint from every training/validation seed range
DRIVERS = ("constant-velocity", "idm-planner", "expert")


def run_episode(job: tuple[str, str, int, float]) -> dict:
    scenario, driver, seed, difficulty = job
    import gymnasium as gym

    import focalad_rl.envs  # noqa: F401  (registers the ids in spawned workers)
    from focalad_rl.envs.idm_planner import IDMPlanner
    from focalad_rl.envs.simple_plans import constant_velocity_plan, null_action
    from focalad_rl.scene import env_id

    env = gym.make(env_id(scenario), config={"ego_driver": "expert" if driver == "expert" else "policy",
                                             "difficulty": difficulty})
    obs, info = env.reset(seed=seed)
    done, steps = False, 0
    planner = IDMPlanner()
    while not done:
        if driver == "expert":
            action = null_action()
        else:
            action = planner.plan(obs) if driver == "idm-planner" else constant_velocity_plan(obs)
        obs, _, term, trunc, info = env.step(action)
        steps += 1
        done = term or trunc
    return {"scenario": scenario, "driver": driver, "seed": seed, "failed": bool(term or not trunc),
            "collided": bool(info["crashed"]), "off_road": not bool(info["on_road"]), "steps": steps,
            "adversary": info["adversary"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--difficulty", type=float, default=0.5)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()

    from focalad_rl.metrics import wilson_interval

    jobs = [(s, d, SEED_BASE + i, args.difficulty) for s in SCENARIOS for d in DRIVERS for i in range(args.seeds)]
    start = time.perf_counter()
    with mp.get_context("spawn").Pool(args.workers) as pool:
        records = pool.map(run_episode, jobs, chunksize=4)
    wall = time.perf_counter() - start

    summary = {}
    for scenario in SCENARIOS:
        row = {"scenario": scenario, "seeds": args.seeds, "difficulty": args.difficulty}
        for driver in DRIVERS:
            mine = [r for r in records if r["scenario"] == scenario and r["driver"] == driver]
            failed, collided = sum(r["failed"] for r in mine), sum(r["collided"] for r in mine)
            row[driver] = {"failure_rate": failed / len(mine), "failure_ci95": list(wilson_interval(failed, len(mine))),
                           "collision_rate": collided / len(mine),
                           "collision_ci95": list(wilson_interval(collided, len(mine))), "n": len(mine)}
        row["bites"] = row["constant-velocity"]["failure_rate"] >= 0.5
        row["solvable"] = row["expert"]["failure_rate"] <= 0.1
        summary[scenario] = row
        print(json.dumps(row))
    total = {"benchmark": "scenario_bite", "wall_s": round(wall, 1), "episodes": len(records),
             "all_solvable": all(r["solvable"] for r in summary.values()),
             "cut_in_and_sudden_brake_bite": summary["cut-in"]["bites"] and summary["sudden-brake"]["bites"]}
    print(json.dumps(total))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"summary": summary, "total": total, "episodes": records}, indent=1))


if __name__ == "__main__":
    main()
