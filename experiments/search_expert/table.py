"""Failure % per scenario [Wilson 95 %], wall seconds per episode and ms per decision of every policy in
`focalad-rl evaluate` metrics files.

    .venv/bin/python experiments/search_expert/table.py runs/.../metrics.json [more metrics.json ...]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from focalad_rl.metrics.intervals import wilson_interval


def rows(path: str) -> list[str]:
    data = json.loads(Path(path).read_text())["closed_loop"]
    difficulty = data["protocol"]["difficulty"]
    base, count = data["protocol"]["seed_base"], data["protocol"]["episodes_per_scenario"]
    seeds = f"{base}-{base + count - 1}"
    out = []
    for name, result in data["policies"].items():
        records = result["records"]
        cells = []
        for scenario in data["protocol"]["scenarios"] + ["pooled"]:
            mine = [r for r in records if scenario in ("pooled", r["scenario"])]
            failed = sum(r["failure"] for r in mine)
            low, high = wilson_interval(failed, len(mine))
            cells.append(f"{100 * failed / len(mine):.0f} [{100 * low:.0f}, {100 * high:.0f}]")
        per_episode = result["wall_s"] / len(records)
        per_decision = 1000 * result["wall_s"] / sum(r["extra"]["steps"] for r in records)
        out.append(f"| {difficulty} | {seeds} | {name} | " + " | ".join(cells)
                   + f" | {per_episode:.2f} | {per_decision:.0f} |")
    return out


if __name__ == "__main__":
    scenarios = json.loads(Path(sys.argv[1]).read_text())["closed_loop"]["protocol"]["scenarios"]
    print("| difficulty | seeds | policy | " + " | ".join(scenarios) + " | pooled | s / episode | ms / decision |")
    print("|---|---|---|" + "---:|" * (len(scenarios) + 3))
    for path in sys.argv[1:]:
        print("\n".join(rows(path)))
