"""Paired tests between a recipe's runs and one policy under each shift of a ``--closed-loop shift:...`` file.

    .venv/bin/python experiments/e2e_finetune/shift_paired.py experiments/e2e_finetune/results/shift_tokens_d1.0.json.gz \
        --recipe e2e-tokens --against focalad-highway-ppo

Per episode (scenario, seed) and condition: the share of the recipe's runs (``RECIPE-sN``) that fail it minus
whether the other policy fails it; an exact sign test over the episodes where that is not 0, Holm-corrected over the
conditions (unshifted and each shift). Validation-block files: descriptive, they chose nothing.
"""

from __future__ import annotations

import argparse
import re

from focalad_rl.metrics.multiple_comparisons import holm
from focalad_rl.report.findings import exact_binomial_p
from focalad_rl.runs import read_json


def failures(records: list[dict]) -> dict[tuple[str, int], bool]:
    return {(r["scenario"], r["seed"]): bool(r["failure"]) for r in records}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("metrics")
    parser.add_argument("--recipe", required=True)
    parser.add_argument("--against", required=True)
    args = parser.parse_args()
    policies = read_json(args.metrics)["closed_loop"]["policies"]
    runs = [name for name in policies if re.fullmatch(rf"{re.escape(args.recipe)}-s\d+", name)]
    conditions = ["unshifted", *policies[args.against].get("shifts", {})]
    rows = []
    for condition in conditions:
        def records(name, condition=condition):
            part = policies[name] if condition == "unshifted" else policies[name]["shifts"][condition]
            return failures(part["records"])
        other, mine = records(args.against), [records(name) for name in runs]
        diffs = [sum(m[e] for m in mine) / len(mine) - other[e] for e in other]
        better, worse = sum(d < 0 for d in diffs), sum(d > 0 for d in diffs)
        rate = 100 * sum(sum(m.values()) for m in mine) / sum(len(m) for m in mine)
        rows.append((condition, rate, 100 * sum(other.values()) / len(other), better, worse,
                     exact_binomial_p(better, worse)))
    adjusted, _ = holm([r[-1] for r in rows])
    print(f"| condition | {args.recipe} ({len(runs)} runs) | {args.against} | episodes {args.recipe} fails less | "
          "more | p | Holm p |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for (condition, rate, other_rate, better, worse, p), q in zip(rows, adjusted, strict=True):
        print(f"| {condition} | {rate:.1f} | {other_rate:.1f} | {better} | {worse} | {p:.2g} | {q:.2g} |")


if __name__ == "__main__":
    main()
