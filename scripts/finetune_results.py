"""Before / after / baselines closed-loop table for docs/results/finetune.md, from committed evaluate outputs.

    .venv/bin/python scripts/finetune_results.py docs/results/closed_loop_before.json \
        docs/results/closed_loop_after.json --ppo docs/results/finetune_run.json --out docs/results/finetune.md

Every input is a ``focalad-rl evaluate --closed-loop`` metrics.json (policies played the same held-out seeds,
checked here) or a fine-tune run's metrics.json. Rates are percentages with 95% Wilson intervals.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def pct(rate: dict) -> str:
    low, high = rate["ci"]
    return f"{100 * rate['rate']:.1f} [{100 * low:.1f}, {100 * high:.1f}]"


def num(value, digits: int = 2) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("evaluations", nargs="+", type=Path)
    parser.add_argument("--ppo", type=Path, action="append", default=[], help="fine-tune metrics.json (repeat)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--commands", nargs="*", default=[], help="the commands that produced the inputs")
    args = parser.parse_args()

    policies, seeds = {}, None
    for path in args.evaluations:
        block = json.loads(path.read_text())["closed_loop"]
        these = block["protocol"]["seeds"]
        if seeds is not None and these != seeds:
            raise SystemExit(f"{path}: played other seeds than {args.evaluations[0]}; not comparable")
        seeds = these
        policies.update(block["policies"])
    scenarios = sorted(next(iter(policies.values()))["table"]["scenarios"])

    lines = ["# PPO fine-tuning: before / after / baselines (closed loop)", "",
             "Held-out seeds (disjoint from training), the same episodes for every policy: "
             + ", ".join(f"{s}: {len(v)}" for s, v in seeds.items()) + ".", ""]
    if args.commands:
        lines += ["Commands:", ""] + [f"    {c}" for c in args.commands] + [""]
    lines += ["## Collision rate (%) per scenario, 95% Wilson interval", "",
              "| policy | " + " | ".join(scenarios) + " | adversarial pooled | increase factor |",
              "|---|" + "---:|" * (len(scenarios) + 2)]
    for name, p in policies.items():
        t = p["table"]
        lines.append(f"| {name} | " + " | ".join(pct(t["scenarios"][s]["collision"]) for s in scenarios)
                     + f" | {pct(t['adversarial']['collision'])} | {num(t['collision_increase_factor'])} |")
    lines += ["", "## Pooled adversarial episodes", "",
              "| policy | success (%) | route completion | progress (m) | efficiency | comfort | driving score |",
              "|---|---:|---:|---:|---:|---:|---:|"]
    for name, p in policies.items():
        a = p["table"]["adversarial"]
        lines.append(f"| {name} | {pct(a['success'])} | {num(a['route_completion'])} | {num(a['progress_m'], 0)} | "
                     f"{num(a['efficiency'])} | {num(a['comfort'])} | {num(a['driving_score'])} |")
    lines += ["", "## Nominal episodes", "", "| policy | collision (%) | progress (m) | driving score |",
              "|---|---:|---:|---:|"]
    for name, p in policies.items():
        n = p["table"]["scenarios"]["nominal"]
        lines.append(f"| {name} | {pct(n['collision'])} | {num(n['progress_m'], 0)} | {num(n['driving_score'])} |")
    for path in args.ppo:
        run = json.loads(path.read_text())
        last = run["history"][-1]
        lines += ["", f"## Fine-tuning run `{path.name}`", "",
                  f"{run['frames']} env decisions, {run['iterations']} PPO iterations, {run['wall_s']:.0f} s wall "
                  f"({run['frames_per_s']:.1f} frames/s, collection + updates). Last iteration: episode return "
                  f"{last.get('episode_return', float('nan')):.2f}, collision rate "
                  f"{last.get('collision_rate', float('nan')):.2f} (stochastic policy, training mixture), "
                  f"KL to prior {last.get('kl_prior', 0):.3f}, explained variance "
                  f"{last.get('explained_variance', float('nan')):.2f}."]
    args.out.write_text("\n".join(lines) + "\n")
    print(args.out.read_text())


if __name__ == "__main__":
    main()
