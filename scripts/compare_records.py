"""Do two closed-loop results hold the same episodes? Per policy pair: records that differ, outcomes that differ.

    git show 765a46d:experiments/shipped_results/results/closed_loop_d1.0.json > /tmp/before.json
    .venv/bin/python scripts/compare_records.py /tmp/before.json experiments/shipped_results/results/closed_loop_d1.0.json \
        focalad-highway:focalad-highway idm-planner:idm-planner

Reads two ``focalad-rl evaluate`` metrics files (or ``compare_closed_loop`` results) and, for each ``OLD:NEW``
label pair, compares each episode of the new file with the old file's episode of the same scenario and seed (the
new file may hold a subset, e.g. one suite): how many differ in any measured field (wall-clock time excluded) and
how many differ beyond float32 noise (1e-6 relative), how many differ in their outcome (collided, off-road, completed).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

OUTCOME = ("collided", "off_road", "completed")
RELATIVE = 1e-6  # float32 noise: the same episode replayed on another CPU differs in the last digits


def same(x, y, relative: float) -> bool:
    """Equal up to ``relative`` for numbers, key by key for dicts (wall-clock ``wall_s`` ignored), exactly otherwise."""
    if isinstance(x, dict) and isinstance(y, dict):
        keys = (set(x) | set(y)) - {"wall_s"}
        return all(same(x.get(k), y.get(k), relative) for k in keys)
    if isinstance(x, float | int) and isinstance(y, float | int) and not isinstance(x, bool):
        return abs(x - y) <= relative * max(abs(x), abs(y))
    return x == y


def records(path: Path) -> dict[str, list[dict]]:
    result = json.loads(path.read_text())
    policies = result.get("closed_loop", result)["policies"]
    return {name: entry["records"] for name, entry in policies.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path)
    parser.add_argument("new", type=Path)
    parser.add_argument("pairs", nargs="+", metavar="OLD:NEW")
    args = parser.parse_args()
    old, new = records(args.old), records(args.new)
    for pair in args.pairs:
        a, _, b = pair.partition(":")
        by_episode = {(r["scenario"], r["seed"]): r for r in old[a]}
        second = new[b]
        missing = [key for key in ((r["scenario"], r["seed"]) for r in second) if key not in by_episode]
        if missing:
            raise SystemExit(f"{pair}: {len(missing)} episodes of the new file are not in the old one, e.g. {missing[0]}")
        first = [by_episode[(r["scenario"], r["seed"])] for r in second]  # the new file may hold a subset (a suite)
        differ = sum(not same(x, y, 0.0) for x, y in zip(first, second))
        beyond = sum(not same(x, y, RELATIVE) for x, y in zip(first, second))
        outcome = sum(any(x[k] != y[k] for k in OUTCOME) for x, y in zip(first, second))
        print(f"{pair}: {len(first)} episodes (of {len(by_episode)}), {differ} records differ "
              f"({beyond} by more than {RELATIVE:g} relative), {outcome} outcomes differ")


if __name__ == "__main__":
    main()
