"""Markdown table of attack success rates from mined scenario files (``focalad-rl mine`` outputs).

    .venv/bin/python scripts/asr_table.py experiments/shipped_results/results/mined/*_b8.json --out experiments/shipped_results/results/asr_b8.md

One row per file (the policy it was mined against): attack success rate (%) per scenario and pooled with the
95 % Wilson interval, base episodes, draws played, certificate failures among the draws it played, and wall time.
Adaptive ASR: every file mined against its own policy on the same base seeds (checked). Files that differ in
attacker (``--attacker``), budget or certificate get one row each, those columns saying which.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from focalad_rl.evaluation.scenario_file import load_scenario_file

SCENARIOS = ("cut-in", "sudden-brake", "tailgate", "blind-spot", "merge")


def cell(row: dict) -> str:
    low, high = row["ci95"]
    return f"{100 * row['rate']:.0f} [{100 * low:.0f}, {100 * high:.0f}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    data = [(path, load_scenario_file(path)) for path in args.files]
    searches = {(tuple(d["search"]["base_seeds"]), tuple(d["search"]["scenarios"])) for _, d in data}
    if len(searches) != 1:
        raise SystemExit(f"asr_table: the files were not mined on the same base seeds and scenarios: "
                         f"{sorted(searches)}")
    (seeds, _scenarios), = searches
    budgets = sorted({d["search"]["budget"] for _, d in data})
    certificates = sorted({d.get("certificate", "lookahead-expert") for _, d in data})
    lines = [f"# Adaptive attack success rate at budget B = {', '.join(map(str, budgets))}", "",
             (f"Each policy mined on the same held-out base seeds {seeds[0]} … {seeds[1] - 1} of each adversarial "
              f"scenario ({seeds[1] - seeds[0]} per scenario), B draws per base by the row's attacker (random: "
              "severity-stratified random search, the one fine-tuning's adversary pool uses; cem: the cross-entropy "
              "method, never used in training), a draw kept only when the policy fails it and the row's certificate "
              f"({' or '.join(certificates)}) survives it. Attack success rate (%) with 95% Wilson interval; "
              "\"certificate failed\" counts the certificate's failures among the draws it was asked to certify "
              "(the policy's failures)."), "",
             "| policy | attacker | B | certificate | " + " | ".join(SCENARIOS)
             + " | pooled | bases | draws | certificate failed | wall (s) |",
             "|---|---|---:|---|" + "---:|" * (len(SCENARIOS) + 5)]
    for path, d in data:
        asr = d["asr"]
        pooled = asr["pooled"]
        lines.append(f"| {d['mined_against']['name']} | {d['search'].get('method', 'random')} | "
                     f"{d['search']['budget']} | {d.get('certificate', 'lookahead-expert')} | " + " | ".join(cell(asr[s]) if s in asr else "–"
                                                                  for s in SCENARIOS)
                     + f" | **{cell(pooled)}** | {pooled['n']} | {pooled['draws']} | "
                       f"{pooled['certificate_failed']}/{pooled['certified_draws']} | {d['wall_s']:.0f} |")
    lines += ["", ("A certificate mined against itself has attack success 0 by construction; its "
              "\"certificate failed\" column is then its own failure count over every draw it played. A policy "
              "whose failures the certificate also fails (the expert's) is beaten less often than its raw failure "
              "count suggests: those draws are discarded as unfair."), "",
              "Files: " + ", ".join(f"`{p}`" for p, _ in data), ""]
    args.out.write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
