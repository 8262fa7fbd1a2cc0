"""Closed-loop tables (before / after / references) from committed evaluate outputs, e.g. experiments/shipped_results/results/closed_loop_d0.5.md.

    .venv/bin/python scripts/finetune_results.py experiments/shipped_results/results/closed_loop_d0.5.json --out experiments/shipped_results/results/closed_loop_d0.5.md \
        --title "..." --paired focalad-highway:focalad-highway-ppo [--ppo RUN/metrics.json]

Every input is a ``focalad-rl evaluate --closed-loop`` metrics.json (policies played the same held-out seeds,
checked here) or a fine-tune run's metrics.json. Rates are percentages with 95% Wilson intervals.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from focalad_rl.runs import read_json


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
    parser.add_argument("--title", default="PPO fine-tuning: before / after / baselines (closed loop)")
    parser.add_argument("--paired", nargs="*", default=[], metavar="A:B",
                        help="policy pairs to compare episode by episode (exact McNemar on failure)")
    args = parser.parse_args()

    policies, seeds, difficulty, mined = {}, None, None, None
    for path in args.evaluations:
        block = read_json(path)["closed_loop"]
        if "scenario_file" in block["protocol"]:  # a replay of mined scenarios (evaluate --closed-loop FILE.json)
            these, mined = block["protocol"]["scenario_file"], block["protocol"]
        else:
            these = block["protocol"]["seeds"]
        if seeds is not None and (these != seeds or block["protocol"].get("difficulty") != difficulty):
            raise SystemExit(f"{path}: played other seeds or difficulty than {args.evaluations[0]}; not comparable")
        seeds, difficulty = these, block["protocol"].get("difficulty")
        policies.update(block["policies"])
    scenarios = sorted(next(iter(policies.values()))["table"]["scenarios"])

    if mined is not None:
        counts = {s: sum(r["scenario"] == s for r in next(iter(policies.values()))["records"]) for s in scenarios}
        where = (f"The {mined['episodes']} mined scenarios of `{mined['scenario_file']}` (mined against "
                 f"{mined['mined_against'].get('name')}, adversary parameters fixed per episode), the same episodes "
                 "for every policy: " + ", ".join(f"{s}: {n}" for s, n in counts.items()) + ".")
    else:
        where = ("Held-out seeds (disjoint from training), the same episodes for every policy: "
                 + ", ".join(f"{s}: {len(v)}" for s, v in seeds.items()) + f"; difficulty {difficulty}.")
    lines = [f"# {args.title}", "", where, ""]
    if args.commands:
        lines += ["Commands:", ""] + [f"    {c}" for c in args.commands] + [""]
    for metric, title in (("failure", "Failure rate (%) per scenario (any ending but the time limit)"),
                          ("collision", "Collision rate (%) per scenario"),
                          ("off_road", "Off-road rate (%) per scenario")):
        lines += [f"## {title}, 95% Wilson interval", "",
                  "| policy | " + " | ".join(scenarios) + " | adversarial pooled |",
                  "|---|" + "---:|" * (len(scenarios) + 1)]
        for name, p in policies.items():
            t = p["table"]
            lines.append(f"| {name} | " + " | ".join(pct(t["scenarios"][s][metric]) for s in scenarios)
                         + f" | {pct(t['adversarial'][metric])} |")
        lines.append("")
    lines += ["Failure increase factor (adversarial / nominal): "
              + ", ".join(f"{name} {num(p['table'].get('failure_increase_factor'))}" for name, p in policies.items())
              + "."]
    lines += ["", "## Pooled adversarial episodes", "",
              "| policy | success (%) | route completion | progress (m) | efficiency | comfort | driving score |",
              "|---|---:|---:|---:|---:|---:|---:|"]
    for name, p in policies.items():
        a = p["table"]["adversarial"]
        lines.append(f"| {name} | {pct(a['success'])} | {num(a['route_completion'])} | {num(a['progress_m'], 0)} | "
                     f"{num(a['efficiency'])} | {num(a['comfort'])} | {num(a['driving_score'])} |")
    lines += ["", "## Nominal episodes", "", "| policy | failure (%) | progress (m) | driving score |",
              "|---|---:|---:|---:|"]
    for name, p in policies.items():
        n = p["table"]["scenarios"].get("nominal")
        if n is None:  # a mined set has no nominal episodes
            continue
        lines.append(f"| {name} | {pct(n['failure'])} | {num(n['progress_m'], 0)} | {num(n['driving_score'])} |")
    if args.paired:
        from focalad_rl.metrics.multiple_comparisons import holm
        from focalad_rl.report.findings import paired_outcomes

        rows = []  # (label, test): every pair and group of this file is one family
        for pair in args.paired:
            a, b = pair.split(":")
            for group, keep in (("adversarial", lambda r: r["scenario"] != "nominal"),
                                ("nominal", lambda r: r["scenario"] == "nominal")):
                if not any(keep(r) for r in policies[a]["records"]):
                    continue  # e.g. no nominal episodes in a mined set
                rows.append((f"{a} → {b}, {group}",
                             paired_outcomes([r for r in policies[a]["records"] if keep(r)],
                                             [r for r in policies[b]["records"] if keep(r)], "failure")))
        adjusted, significant = holm([test["p_value"] for _, test in rows])
        lines += ["", (f"## Paired failure differences (exact McNemar on the same episodes; Holm-corrected over the "
                      f"{len(rows)} comparisons of this table, significant at corrected p < 0.05)"), "",
                  "| A → B | episodes | A failed, B not | B failed, A not | p | Holm p | significant |",
                  "|---|---:|---:|---:|---:|---:|---|"]
        for (label, test), p_holm, yes in zip(rows, adjusted, significant, strict=True):
            lines.append(f"| {label} | {test['episodes']} | {test['fixed']} | {test['broken']} | "
                         f"{test['p_value']:.3g} | {p_holm:.3g} | {'yes' if yes else 'no'} |")
    for path in args.ppo:
        run = read_json(path)
        last = run["history"][-1]
        lines += ["", f"## Fine-tuning run `{path.name}`", "",
                  (f"{run['frames']} env decisions, {run['iterations']} PPO iterations, {run['wall_s']:.0f} s wall "
                  f"({run['frames_per_s']:.1f} frames/s, collection + updates). Last iteration: episode return "
                  f"{last.get('episode_return', float('nan')):.2f}, collision rate "
                  f"{last.get('collision_rate', float('nan')):.2f} (stochastic policy, training mixture), "
                  f"KL to prior {last.get('kl_prior', 0):.3f}, explained variance "
                  f"{last.get('explained_variance', float('nan')):.2f}.")]
    args.out.write_text("\n".join(lines) + "\n")
    print(args.out.read_text())


if __name__ == "__main__":
    main()
