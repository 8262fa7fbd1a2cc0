"""How fast is adversary mining? Base episodes per minute at budget B on the fast simulation with workers.

    python benchmarks/mine_speed.py --policy idm-planner --seeds 20 --budget 8 --workers 2

mines ``--seeds`` held-out base seeds of each of the five adversarial scenarios (20 → 100 base episodes)
against ``--policy`` with :func:`focalad_rl.evaluation.mining.mine` (random search, the lookahead-expert
certificate on every failing draw, the search of a base stopping at its first certified failure) and prints one
JSON line: wall time, base episodes, draws and certificates played, the pooled attack success rate, and whether
the target (100 base episodes at B = 8 in <= 600 s on the 2 cores) is met. ``--out FILE`` also writes
the mined scenario file. Writes nothing else.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

SCENARIOS = ("cut-in", "sudden-brake", "tailgate", "blind-spot", "merge")
TARGET_S = 600.0  # 100 base episodes at B = 8
TARGET_BASES = 100


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="idm-planner", help="a policy name or checkpoint directory")
    parser.add_argument("--seeds", type=int, default=20, help="base seeds per scenario")
    parser.add_argument("--budget", type=int, default=8)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=SCENARIOS)
    parser.add_argument("--out", type=Path, default=None, help="also write the mined scenario file here")
    args = parser.parse_args()

    from focalad_rl.evaluation.mining import SEED_RANGES, mine
    from focalad_rl.evaluation.policies import policy_from_spec
    from focalad_rl.evaluation.scenario_file import scenario_file
    from focalad_rl.runs import write_json_atomic

    low = SEED_RANGES["held-out"][0]
    seeds = list(range(low, low + args.seeds))
    policy = policy_from_spec(args.policy)
    start = time.perf_counter()
    result = mine(policy, args.scenarios, seeds, args.budget, workers=args.workers)
    wall = time.perf_counter() - start
    draws = [d for b in result["bases"] for d in b["draws"]]
    bases = len(result["bases"])
    line = {"benchmark": "mine_speed", "policy": policy.name, "budget": args.budget, "workers": args.workers,
            "base_episodes": bases, "draws": len(draws),
            "certificates": sum(d["certificate"] is not None for d in draws), "wall_s": round(wall, 1),
            "s_per_base": round(wall / bases, 3), "asr_pooled": result["asr"]["pooled"],
            "target": f"{TARGET_BASES} base episodes at B = 8 in <= {TARGET_S:.0f} s",
            "met": bool(args.budget >= 8 and bases >= TARGET_BASES and wall <= TARGET_S * bases / TARGET_BASES),
            "cpus": os.cpu_count(), "load_1min": round(os.getloadavg()[0], 2)}
    if args.out is not None:
        search = {"method": "random", "budget": args.budget, "seed_range": "held-out",
                  "base_seeds": [seeds[0], seeds[-1] + 1], "scenarios": list(args.scenarios), "duration": 15.0,
                  "certify_all": False}
        write_json_atomic(args.out, scenario_file(policy, args.policy, result, search), strict=True)
    print(json.dumps(line))


if __name__ == "__main__":
    main()
