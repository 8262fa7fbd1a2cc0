"""What a recipe's runs do in one scenario type, from their committed test-block records: failures, lane changes
per episode, the failures that include a lane change, and the mean speed.

    .venv/bin/python experiments/e2e_finetune/scenario_behaviour.py sudden-brake e2e e2e-tokens scene scene-tokens

Reads ``results/test_RECIPE-sN_d1.0.json.gz`` (``--difficulty`` for another); every run of a recipe pooled.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from focalad_rl.runs import read_json

RESULTS = Path(__file__).parent / "results"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario")
    parser.add_argument("recipes", nargs="+")
    parser.add_argument("--difficulty", default="1.0")
    args = parser.parse_args()
    print(f"| recipe ({args.scenario}, d {args.difficulty}) | runs | episodes | failures | lane changes per episode | "
          "failures with a lane change | mean speed (m/s) |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for recipe in args.recipes:
        files = sorted(RESULTS.glob(f"test_{recipe}-s[0-9]_d{args.difficulty}.json.gz"))
        rows = []
        for path in files:
            policies = read_json(path)["closed_loop"]["policies"]
            name = next(n for n in policies if n.startswith(f"{recipe}-s") and n[len(recipe) + 2:].isdigit())
            rows += [r for r in policies[name]["records"] if r["scenario"] == args.scenario]
        failed = [r for r in rows if r["failure"]]
        changes = [r["extra"].get("lane_changes", 0) for r in rows]
        print(f"| {recipe} | {len(files)} | {len(rows)} | {len(failed)} | {statistics.mean(changes):.2f} | "
              f"{sum(r['extra'].get('lane_changes', 0) > 0 for r in failed)} | "
              f"{statistics.mean(r['mean_speed'] for r in rows):.1f} |")


if __name__ == "__main__":
    main()
