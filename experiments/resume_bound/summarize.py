"""Summarise experiments/resume_bound (written by run.sh beside it): resumed vs uninterrupted fine-tunes.

    .venv/bin/python experiments/resume_bound/summarize.py experiments/resume_bound > summary.md
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

SEEDS = (0, 1, 2)


def failed(record: dict) -> bool:
    """Failure = any ending but the time limit (collision, off-road, other termination)."""
    if "failure" in record:
        return bool(record["failure"])
    return bool(record["collided"] or record["off_road"] or not record["completed"])


def _number(value) -> float:
    return float("nan") if value is None else float(value)  # metrics.json writes nan as null


def pct(rate: dict) -> str:
    low, high = rate["ci"]
    return f"{100 * rate['rate']:.0f}% [{100 * low:.0f}, {100 * high:.0f}]"


def main(root: Path) -> None:
    closed = json.loads((root / "closed_loop.json").read_text())["closed_loop"]["policies"]
    rows, deltas = [], {"failure": [], "return": [], "score": []}
    full_failure, full_return = [], []
    for s in SEEDS:
        full, resumed = closed[f"s{s}-full"], closed[f"s{s}-resumed"]
        outcome = {name: {(r["scenario"], r["seed"]): failed(r) for r in closed[name]["records"]}
                   for name in (f"s{s}-full", f"s{s}-resumed")}
        changed = sum(outcome[f"s{s}-full"][k] != outcome[f"s{s}-resumed"][k] for k in outcome[f"s{s}-full"])
        hist = {k: json.loads((root / f"finetune_s{s}-{k}.json").read_text())["history"] for k in ("full", "resumed")}
        same_prefix = all(hist["full"][i][key] == hist["resumed"][i][key] for i in range(2)
                          for key in ("episode_return", "loss_critic", "kl_prior"))
        ret = {k: _number(hist[k][-1]["episode_return"]) for k in hist}
        fa = {k: closed[f"s{s}-{k}"]["table"]["adversarial"]["failure"]["rate"] for k in ("full", "resumed")}
        sc = {k: closed[f"s{s}-{k}"]["table"]["adversarial"]["driving_score"] for k in ("full", "resumed")}
        deltas["failure"].append(abs(fa["resumed"] - fa["full"]))
        deltas["return"].append(abs(ret["resumed"] - ret["full"]))
        deltas["score"].append(abs(sc["resumed"] - sc["full"]))
        full_failure.append(fa["full"])
        full_return.append(ret["full"])
        rows.append(f"| {s} | {pct(full['table']['adversarial']['failure'])} | "
                    f"{pct(resumed['table']['adversarial']['failure'])} | {changed} / {len(outcome[f's{s}-full'])} | "
                    f"{sc['full']:.3f} | {sc['resumed']:.3f} | {ret['full']:.2f} | {ret['resumed']:.2f} | "
                    f"{'yes' if same_prefix else 'no'} |")
    init = next(name for name in closed if not name.startswith("s"))
    print("# Fine-tune resume bound: resumed vs uninterrupted (3 seeds)\n")
    print("Commands: `run.sh` beside this file (raw outputs: `finetune_s*-{full,resumed}.json`, `stop_s*.txt`, "
          "`closed_loop.json`/`.txt`, code version in `code_version.txt`). Each fine-tune: "
          "`configs/finetune.yaml` from `pretrained/focalad-highway`, 4 PPO iterations x 128 decisions; the "
          "resumed one was stopped by SIGINT after iteration 2 and resumed with the printed command. Closed "
          "loop: the adversarial suite, 4 held-out seeds x 5 scenarios = 20 episodes, the same for every "
          "checkpoint. Failure = collision, off-road or any non-time-limit ending. Return = mean return of the "
          "episodes that ended in the last training batch.\n")
    print("| seed | failure, uninterrupted | failure, resumed | episodes whose outcome differs | driving score, "
          "unint. | driving score, resumed | return, unint. | return, resumed | iterations 1-2 identical |")
    print("|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    print(f"\nInit checkpoint ({init}) on the same episodes: failure "
          f"{pct(closed[init]['table']['adversarial']['failure'])}, driving score "
          f"{closed[init]['table']['adversarial']['driving_score']:.3f}.\n")
    spread_f = max(full_failure) - min(full_failure)
    finite = [r for r in full_return if math.isfinite(r)]
    spread_r = max(finite) - min(finite) if finite else float("nan")
    print(f"Bound (max over the 3 seeds): |failure resumed - uninterrupted| <= {100 * max(deltas['failure']):.0f} "
          f"points, |driving score| <= {max(deltas['score']):.3f}, |final training return| <= "
          f"{max(deltas['return']):.2f}; for scale, the uninterrupted runs differ among seeds by "
          f"{100 * spread_f:.0f} points of failure and {spread_r:.2f} in return.")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
