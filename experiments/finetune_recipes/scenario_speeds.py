"""Mean speed (m/s) per scenario and policy of a closed-loop result file: how fast each policy drives where.

    .venv/bin/python experiments/finetune_recipes/scenario_speeds.py experiments/finetune_recipes/results/closed_loop_d1.0.json \
        focalad-highway accel-s0 accel-s1 accel-s2 lane-s0 lane-s1 lane-s2 anchor-s0 anchor-s1 anchor-s2 \
        pool-s0 pool-s1 pool-s2

Prints a markdown table (rows: policies, columns: scenarios) from the episodes' ``mean_speed`` records.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("result", type=Path, help="a focalad-rl evaluate metrics.json (closed loop)")
    parser.add_argument("policies", nargs="+")
    args = parser.parse_args()
    policies = json.loads(args.result.read_text())["closed_loop"]["policies"]
    unknown = [name for name in args.policies if name not in policies]
    if unknown:
        raise SystemExit(f"{args.result}: no policy {', '.join(unknown)} (has: {', '.join(sorted(policies))})")
    scenarios = sorted({r["scenario"] for r in policies[args.policies[0]]["records"]})
    print("| policy | " + " | ".join(scenarios) + " |")
    print("|---|" + "---:|" * len(scenarios))
    for name in args.policies:
        records = policies[name]["records"]
        speeds = [statistics.mean(r["mean_speed"] for r in records if r["scenario"] == s) for s in scenarios]
        print(f"| {name} | " + " | ".join(f"{v:.1f}" for v in speeds) + " |")


if __name__ == "__main__":
    main()
