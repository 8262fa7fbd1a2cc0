"""Choose the escape rule's thresholds (TTC, hold) on the validation block.

    nice -n 10 .venv/bin/python experiments/escape_rule/sweep.py --episodes 20 --difficulty 1.0 \
        --out experiments/escape_rule/sweep_d1.0.json

Every setting and the pretrained plan it builds on play the same validation episodes (closed-loop seeds from
the validation block's start, every adversarial scenario), so the rows are paired. Prints a markdown table of
failure per scenario and pooled, with 95 % Wilson intervals, and the lane changes each setting started.
"""

from __future__ import annotations

import argparse
import json
import time

from focalad_rl.evaluation.closed_loop import compare_closed_loop
from focalad_rl.evaluation.escape_rule import EscapeRulePolicy
from focalad_rl.evaluation.policies import FocalADPolicy
from focalad_rl.evaluation.protocol import BLOCKS

SETTINGS = "1:4,2:4,3:4,2:2"  # ttc s : hold decisions, the first round


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--difficulty", type=float, default=1.0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--checkpoint", default="pretrained/focalad-highway")
    parser.add_argument("--settings", default=SETTINGS, help="TTC:HOLD,... (s : decisions)")
    parser.add_argument("--suites", default="adversarial", help="closed-loop suites, comma-separated")
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    settings = [(float(t), int(h)) for t, h in (item.split(":") for item in args.settings.split(","))]
    policies = [FocalADPolicy(args.checkpoint, name="pretrained-plan")]
    policies += [EscapeRulePolicy(args.checkpoint, ttc=ttc, hold=hold, name=f"escape-ttc{ttc:g}-hold{hold}")
                 for ttc, hold in settings]
    start = time.perf_counter()
    result = compare_closed_loop(policies, args.suites.split(","), args.episodes, BLOCKS["validation"].closed_loop[0],
                                 args.difficulty, workers=args.workers)
    result["wall_s"] = round(time.perf_counter() - start, 1)
    result["command"] = ("experiments/escape_rule/sweep.py " + " ".join(
        f"--{k.replace('_', '-')} {v}" for k, v in vars(args).items()))
    with open(args.out, "w") as f:
        json.dump(result, f, separators=(",", ":"), allow_nan=False)
    scenarios = result["protocol"]["scenarios"]
    print("| policy | " + " | ".join(scenarios) + " | pooled adversarial | s/episode |")
    print("|---|" + "---:|" * (len(scenarios) + 2))
    for name, p in result["policies"].items():
        table = p["table"]
        cells = [_rate(table["scenarios"][s]["failure"]) for s in scenarios]
        cells.append(_rate(table["adversarial"]["failure"]) if table["adversarial"]["n"] else "-")
        print(f"| {name} | " + " | ".join(cells) + f" | {p['wall_s'] / len(p['records']):.2f} |")
    print(f"\n{result['wall_s']} s in all")


def _rate(entry: dict) -> str:
    low, high = entry["ci"]
    return f"{100 * entry['rate']:.0f}% [{100 * low:.0f}, {100 * high:.0f}]"


if __name__ == "__main__":
    main()
