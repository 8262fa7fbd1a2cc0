"""Several seeds per recipe on the same closed-loop episodes: per-seed failure, the spread across seeds, the pooled
rate, and paired tests between recipes (Holm-corrected as one family).

    .venv/bin/python experiments/e2e_finetune/seed_table.py runs/evaluate/e2e-study-test-*-d1.0/metrics.json \
        --recipes pretrained=focalad-highway shipped=focalad-highway-ppo escape-rule idm-mobil-planner \
        --paired e2e:scene e2e:head --out experiments/e2e_finetune/results/test_d1.0.md

Inputs are ``focalad-rl evaluate --closed-loop`` metrics.json files (``.json.gz`` too) that played the same seeds
(checked). A policy named ``RECIPE-sSEED`` belongs to RECIPE; ``--recipes LABEL=POLICY`` (or just POLICY) adds a
single-run row. Failure = any ending but the time limit, as the evaluator records it.

The paired test of recipe A against B, per adversarial episode e (scenario, seed): the share of A's runs that fail
e minus the share of B's; an exact sign test over the episodes where that differs from 0. It conditions on the
trained runs (it says whether these runs differ on these episodes); the per-seed spread beside it says how much the
training seed moves the rate.
"""

from __future__ import annotations

import argparse
import re
import statistics
from collections import defaultdict
from pathlib import Path

from focalad_rl.metrics.intervals import wilson_interval
from focalad_rl.metrics.multiple_comparisons import holm
from focalad_rl.report.findings import exact_binomial_p
from focalad_rl.runs import read_json

SEEDED = re.compile(r"^(?P<recipe>.+)-s(?P<seed>\d+)$")


def load(path: Path) -> dict:
    return read_json(path)["closed_loop"]


def failures(records: list[dict]) -> dict[tuple[str, int], bool]:
    """{(scenario, seed): failed} over one policy's records."""
    return {(r["scenario"], r["seed"]): bool(r["failure"]) for r in records}


def pct(k: int, n: int) -> str:
    low, high = wilson_interval(k, n)
    return f"{100 * k / n:.1f} [{100 * low:.1f}, {100 * high:.1f}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("evaluations", nargs="+", type=Path)
    parser.add_argument("--recipes", nargs="*", default=[], metavar="LABEL=POLICY",
                        help="single-run rows (references), by policy name")
    parser.add_argument("--paired", nargs="*", default=[], metavar="A:B", help="recipe (or label) pairs to test")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--title", default="")
    parser.add_argument("--commands", nargs="*", default=[])
    args = parser.parse_args()

    runs: dict[str, dict[str, dict]] = defaultdict(dict)  # recipe -> {seed label: outcomes}
    seeds_of_block, difficulty, block = None, None, None
    singles = dict(item.split("=", 1) if "=" in item else (item, item) for item in args.recipes)
    for path in args.evaluations:
        result = load(path)
        protocol = result["protocol"]
        if seeds_of_block is None:
            seeds_of_block, difficulty, block = protocol["seeds"], protocol["difficulty"], protocol.get("block")
        elif protocol["seeds"] != seeds_of_block or protocol["difficulty"] != difficulty:
            raise SystemExit(f"{path}: other seeds or difficulty than {args.evaluations[0]}")
        for name, policy in result["policies"].items():
            match = SEEDED.match(name)
            label = next((k for k, v in singles.items() if v == name), None)
            if label is not None:
                runs[label]["-"] = failures(policy["records"])
            elif match:
                runs[match["recipe"]][f"s{match['seed']}"] = failures(policy["records"])
    missing = [k for k in singles if k not in runs]
    if missing:
        raise SystemExit(f"--recipes {missing[0]}: no such policy in the inputs")

    adversarial = [s for s in seeds_of_block if s != "nominal"]
    episodes = [(s, seed) for s in adversarial for seed in seeds_of_block[s]]
    nominal = [("nominal", seed) for seed in seeds_of_block.get("nominal", [])]
    lines = [f"# {args.title or 'Closed-loop failure by recipe, several seeds'}", "",
             (f"Block: {block}, difficulty {difficulty}; {len(episodes)} adversarial episodes "
             f"({', '.join(f'{s}: {len(seeds_of_block[s])}' for s in adversarial)}) and {len(nominal)} nominal, the "
             "same for every run. Failure = any ending but the time limit; 95% Wilson intervals."), ""]
    if args.commands:
        lines += ["Commands:", "", *[f"    {c}" for c in args.commands], ""]
    lines += ["## Adversarial failure (%), pooled over the scenario types", "",
              "| recipe | runs | per run | mean ± sd over runs | all runs pooled | nominal failures |",
              "|---|---:|---|---:|---:|---:|"]
    share: dict[str, dict[tuple[str, int], float]] = {}
    for recipe, seeds in runs.items():
        rates = [100 * sum(o[e] for e in episodes) / len(episodes) for o in seeds.values()]
        k = sum(o[e] for o in seeds.values() for e in episodes)
        n = len(episodes) * len(seeds)
        nom = sum(o[e] for o in seeds.values() for e in nominal)
        spread = f"{statistics.mean(rates):.1f} ± {statistics.stdev(rates):.1f}" if len(rates) > 1 else "–"
        per_run = ", ".join(f"{s} {r:.1f}" for s, r in zip(seeds, rates, strict=True))
        lines.append(f"| {recipe} | {len(seeds)} | {per_run} | {spread} | {pct(k, n)} | "
                     f"{nom} / {len(nominal) * len(seeds)} |")
        share[recipe] = {e: sum(o[e] for o in seeds.values()) / len(seeds) for e in episodes}
    lines += ["", "## Per scenario type (%), all runs pooled", "",
              "| recipe | " + " | ".join(adversarial) + " |", "|---|" + "---:|" * len(adversarial)]
    for recipe, seeds in runs.items():
        cells = []
        for s in adversarial:
            eps = [(s, seed) for seed in seeds_of_block[s]]
            cells.append(pct(sum(o[e] for o in seeds.values() for e in eps), len(eps) * len(seeds)))
        lines.append(f"| {recipe} | " + " | ".join(cells) + " |")
    if args.paired:
        tests = []
        for pair in args.paired:
            a, b = pair.split(":")
            if a not in share or b not in share:
                raise SystemExit(f"--paired {pair}: known recipes are {', '.join(share)}")
            worse = sum(share[a][e] > share[b][e] for e in episodes)  # A fails more of its runs on e than B
            better = sum(share[a][e] < share[b][e] for e in episodes)
            tests.append((a, b, better, worse, exact_binomial_p(better, worse)))
        adjusted, rejected = holm([t[4] for t in tests])
        lines += ["", "## Paired tests (exact sign test over episodes, Holm-corrected as one family)", "",
                  "| A vs B | episodes where A fails less | where A fails more | p | Holm p | significant |",
                  "|---|---:|---:|---:|---:|---|"]
        for (a, b, better, worse, p), q, r in zip(tests, adjusted, rejected, strict=True):
            lines.append(f"| {a} vs {b} | {better} | {worse} | {p:.2g} | {q:.2g} | {'yes' if r else 'no'} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
