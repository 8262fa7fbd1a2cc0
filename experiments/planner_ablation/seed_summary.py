"""Across-seed summary of closed-loop evaluations: mean, range and pooled Wilson interval per policy group.

    .venv/bin/python experiments/planner_ablation/seed_summary.py \
        experiments/planner_ablation/planner_ablation_d0.5.json --reference noelai \
        --out experiments/planner_ablation/planner_ablation_seeds.md

(also BEFORE.json AFTER_SEEDS.json SB3.json:s0 SB3_S1.json:s1 --reference focalad-highway, as for
experiments/superseded-2026-12-15/finetune_seeds.md)

Inputs are ``focalad-rl evaluate --closed-loop`` (or ``baseline-sb3``) metrics.json files whose policies played
the same held-out seeds (checked). A policy named ``<group>-s<k>`` is training seed k of ``<group>``; any other
name is a group of one (``FILE:sK`` on the command line appends ``-sK`` to a file's unseeded names). Per group:
the pooled adversarial and the nominal failure rate (any ending but the time limit) of each seed, their mean and [min, max] over seeds, the Wilson interval of all the group's episodes pooled, progress and driving
score means, and the change of the adversarial failure rate against ``--reference`` (per seed, then the mean).
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from focalad_rl.metrics.episode_metrics import EpisodeRecord
from focalad_rl.metrics.intervals import wilson_interval

SEED_SUFFIX = re.compile(r"^(?P<group>.+)-s(?P<seed>\d+)$")


def load_policies(items: list[str]) -> dict[str, dict]:
    """Policy name → its closed-loop block, refusing files that played other episodes.

    An item ``FILE:sK`` names training seed K of a file whose policy names carry no seed (e.g. one
    ``baseline-sb3`` run per seed, each called ``sb3-discrete``): ``-sK`` is appended to them.
    """
    policies, seeds = {}, None
    paths = []
    for item in items:
        path, _, seed = item.partition(":")
        path = Path(path)
        paths.append(path)
        block = json.loads(path.read_text())["closed_loop"]
        if seeds is not None and block["protocol"]["seeds"] != seeds:
            raise SystemExit(f"{path}: played other seeds than {paths[0]}; not comparable")
        seeds = block["protocol"]["seeds"]
        for name, policy in block["policies"].items():
            label = f"{name}-{seed}" if seed and not SEED_SUFFIX.match(name) else name
            if label in policies:
                raise SystemExit(f"{path}: policy {label!r} appears twice; give each run its seed (FILE:sK)")
            policies[label] = policy
    return policies


def group_of(name: str) -> str:
    match = SEED_SUFFIX.match(name)
    return match["group"] if match else name


def rates(policy: dict) -> dict[str, float]:
    """Collision rates and means of one policy from its episode records."""
    records = policy["records"]
    adversarial = [r for r in records if r["scenario"] != "nominal"]
    nominal = [r for r in records if r["scenario"] == "nominal"]
    table = policy["table"]
    return {"adv_events": sum(EpisodeRecord.from_dict(r).failure for r in adversarial), "adv_n": len(adversarial),
            "nom_events": sum(EpisodeRecord.from_dict(r).failure for r in nominal), "nom_n": len(nominal),
            "adv_progress": table["adversarial"]["progress_m"], "adv_score": table["adversarial"]["driving_score"],
            "nom_progress": table["scenarios"]["nominal"]["progress_m"]}


def spread(values: list[float], digits: int = 1, scale: float = 1.0) -> str:
    mean = sum(values) / len(values)
    if len(values) == 1:
        return f"{scale * mean:.{digits}f}"
    return f"{scale * mean:.{digits}f} [{scale * min(values):.{digits}f}, {scale * max(values):.{digits}f}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("evaluations", nargs="+", help="metrics.json files, optionally FILE:sK (see load_policies)")
    parser.add_argument("--reference", help="group the adversarial failure change is measured against")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--commands", nargs="*", default=[], help="the commands that produced the inputs")
    args = parser.parse_args()

    groups: dict[str, list[dict]] = {}
    for name, policy in load_policies(args.evaluations).items():
        groups.setdefault(group_of(name), []).append(rates(policy))
    reference = None
    if args.reference:
        if args.reference not in groups:
            raise SystemExit(f"--reference {args.reference!r} is not one of {sorted(groups)}")
        ref = groups[args.reference]
        reference = sum(r["adv_events"] / r["adv_n"] for r in ref) / len(ref)

    lines = ["# Closed loop across training seeds", "",
             ("Per group: mean over training seeds with [min, max]; the Wilson 95% interval pools every episode "
             "of the group. Rates in %."), ""]
    if args.commands:
        lines += ["Commands:", ""] + [f"    {c}" for c in args.commands] + [""]
    lines += [("| policy | seeds | adversarial failure | pooled [95% CI] | change vs "
              f"{args.reference or '–'} | nominal failure | adversarial progress (m) | nominal progress (m) | "
              "adversarial driving score |"), "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, runs in groups.items():
        adv = [r["adv_events"] / r["adv_n"] for r in runs]
        events, n = sum(r["adv_events"] for r in runs), sum(r["adv_n"] for r in runs)
        low, high = wilson_interval(events, n)
        change = "–"
        if reference:
            change = spread([(a - reference) / reference for a in adv], 1, 100.0)
        lines.append(f"| {name} | {len(runs)} | {spread(adv, 1, 100.0)} | {100 * events / n:.1f} "
                     f"[{100 * low:.1f}, {100 * high:.1f}] | {change} | "
                     f"{spread([r['nom_events'] / r['nom_n'] for r in runs], 1, 100.0)} | "
                     f"{spread([r['adv_progress'] for r in runs], 0)} | {spread([r['nom_progress'] for r in runs], 0)} | "
                     f"{spread([r['adv_score'] for r in runs], 2)} |")
    args.out.write_text("\n".join(lines) + "\n")
    print(args.out.read_text())


if __name__ == "__main__":
    main()
