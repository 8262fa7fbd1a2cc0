"""How far a fine-tuned head moves the plan it executes, per adversarial scenario and phase (validation data only).

    OMP_NUM_THREADS=1 .venv/bin/python experiments/e2e_finetune/refinement_by_scenario.py \
        runs/finetune/e2e-study/named/e2e-query-rule-s1 [...] [--split adversarial-val] \
        [--out experiments/e2e_finetune/results/refinement_by_scenario.md]

Per checkpoint and dataset scenario, the mean forward shift at 1 s (m) of the executed plan from the unrefined
(mode, lane) it executes (½ a t² of the head's mean acceleration: −0.1 m is a −0.2 m/s² brake), early in the
episode (the first ``--early`` decisions, before most adversaries act; a merge car is still on its ramp) and later,
and the share of samples whose executed lane is not the own lane. The nominal anchor holds the head on
nominal-train states; this reads whether it also holds it where the scene is not nominal.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

from focalad_rl.checkpoint import load_checkpoint, load_refinement
from focalad_rl.data.dataset import open_split
from focalad_rl.scene import SCENARIOS

sys.path.insert(0, str(Path(__file__).resolve().parent))
from open_loop_parts import executed_plans  # a sibling script, not a package


@torch.inference_mode()
def shifts(path: str, data, early: int, batch_size: int = 256) -> dict[tuple[str, str], tuple[float, float, int]]:
    """{(scenario, phase): (mean shift at 1 s m, lane-change share, samples)} of the checkpoint at ``path``."""
    model, info, extra = load_checkpoint(path)
    head = load_refinement(model, info, extra)
    if head is None:
        raise SystemExit(f"{path}: no fine-tuned head (refinement) to read")
    sums: dict[tuple[str, str], list[float]] = {}
    for start in range(0, len(data), batch_size):
        batch = data[torch.arange(start, min(start + batch_size, len(data)))]
        out = model(batch)
        _, lane, plain, executed = executed_plans(head, out, batch)
        moved = (executed - plain)[:, 1, 0]
        changed = (lane != 0) if lane is not None else torch.zeros_like(moved, dtype=torch.bool)
        for i, (scenario, step) in enumerate(zip(batch["meta"]["scenario"].tolist(), batch["meta"]["step"].tolist(),
                                                 strict=True)):
            cell = sums.setdefault((SCENARIOS[scenario], "early" if step < early else "later"), [0.0, 0.0, 0])
            cell[0] += float(moved[i])
            cell[1] += float(changed[i])
            cell[2] += 1
    return {key: (s / n, c / n, n) for key, (s, c, n) in sums.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--data", default="data/highway-lapses")
    parser.add_argument("--split", default="adversarial-val")
    parser.add_argument("--early", type=int, default=6, help="decisions (0.5 s each) that count as early")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    if "test" in args.split:
        raise SystemExit(f"--split {args.split}: this diagnostic reads validation splits only")
    data = open_split(args.data, args.split)
    results = {Path(path).name: shifts(path, data, args.early) for path in args.checkpoints}
    keys = sorted({key for result in results.values() for key in result})
    title = (f"# The head's mean forward shift at 1 s (m) and lane-change share, {args.split}, per scenario; "
             f"early = the first {args.early} decisions")
    command = ("    OMP_NUM_THREADS=1 .venv/bin/python experiments/e2e_finetune/refinement_by_scenario.py "
               + " ".join(args.checkpoints))
    first = results[next(iter(results))]
    header = "| checkpoint | " + " | ".join(f"{s} {p} (n {first[(s, p)][2]})" for s, p in keys) + " |"
    rows = [title, "", command, "", header, "|---|" + "---:|" * len(keys)]
    for name, result in results.items():
        cells = (f"{result[k][0]:+.3f} ({100 * result[k][1]:.0f}%)" if k in result else "–" for k in keys)
        rows.append(f"| {name} | " + " | ".join(cells) + " |")
    text = "\n".join(rows) + "\n"
    if args.out:
        Path(args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
