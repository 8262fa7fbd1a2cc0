"""One table from replays of mined sets: each planner's failure on each set, pooled over its scenario types.

    .venv/bin/python experiments/shipped_results/replay_table.py \
        experiments/shipped_results/results/replay_test_*_b32.json.gz --out docs/results/replay_test.md

Inputs are ``focalad-rl evaluate --closed-loop <mined set>`` metrics files; a set's column says whom it was mined
against and by which search. On a set mined against P, P fails every episode (the search kept only P's failures,
each one the certificate survived); every other row is transfer: how often that planner fails the episodes P
failed. Failure = any ending but the time limit, as the evaluator records it; 95% Wilson intervals.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from focalad_rl.metrics.intervals import wilson_interval
from focalad_rl.runs import read_json


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("replays", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    columns, cells, rows = [], {}, []
    for path in args.replays:
        closed = read_json(path)["closed_loop"]
        search = closed["protocol"]["search"]
        column = f"{closed['protocol']['mined_against']['name']} ({search['method']}, B = {search['budget']})"
        columns.append(column)
        for name, part in closed["policies"].items():
            if name not in rows:
                rows.append(name)
            failed = sum(bool(r["failure"]) for r in part["records"])
            cells[name, column] = (failed, len(part["records"]))
    lines = ["# Planners on sets mined against the references (test bases)\n",
             __doc__.split("\n\n")[2].replace("\n", " ").strip() + "\n",
             "Command: `.venv/bin/python experiments/shipped_results/replay_table.py "
             + " ".join(str(p) for p in args.replays) + f" --out {args.out}`; the sets: "
             "`bash experiments/shipped_results/attack_test.sh` and `replay_test.sh`.\n",
             "| planner | " + " | ".join(columns) + " | pooled |", "|---|" + "---:|" * (len(columns) + 1)]
    for name in rows:
        parts, total = [], [0, 0]
        for column in columns:
            failed, n = cells.get((name, column), (0, 0))
            low, high = wilson_interval(failed, n)
            parts.append(f"{100 * failed / n:.0f} [{100 * low:.0f}, {100 * high:.0f}] ({failed}/{n})")
            total = [total[0] + failed, total[1] + n]
        low, high = wilson_interval(*total)
        lines.append(f"| {name} | " + " | ".join(parts)
                     + f" | **{100 * total[0] / total[1]:.0f} [{100 * low:.0f}, {100 * high:.0f}]** |")
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
