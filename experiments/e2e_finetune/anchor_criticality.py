"""Which dataset states an anchor with ``ppo.anchor_max_criticality`` keeps: the share of scenes whose most critical
present agent's label exceeds each threshold, on nominal-train (the anchor's states) and, per scenario and phase,
on adversarial-val (expert-driven openings of the adversaries). Reads labels only: no model, no play.

    OMP_NUM_THREADS=1 .venv/bin/python experiments/e2e_finetune/anchor_criticality.py \
        [--data data/highway-lapses] [--out experiments/e2e_finetune/results/anchor_criticality.md]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from focalad_rl.algos.anchor import scene_criticality
from focalad_rl.data.dataset import open_split
from focalad_rl.scene import SCENARIOS

THRESHOLDS = (0.1, 0.3, 0.5, 0.7)
EARLY = 6  # decisions: the first 3 s, before most adversaries act (a merge car is still on its ramp)


def labels(data: str, split: str, chunk: int = 4096) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """([S] scene criticality, [S] scenario index, [S] decision index) of every sample of ``split``."""
    scenes = open_split(data, split)
    parts = [scenes[torch.arange(a, min(a + chunk, len(scenes)))] for a in range(0, len(scenes), chunk)]
    return (torch.cat([scene_criticality(p) for p in parts]), torch.cat([p["meta", "scenario"] for p in parts]),
            torch.cat([p["meta", "step"] for p in parts]))


def row(name: str, crit: torch.Tensor) -> str:
    shares = " | ".join(f"{100 * float((crit > t).float().mean()):.1f}" for t in THRESHOLDS)
    return f"| {name} | {len(crit)} | {shares} |"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", default="data/highway-lapses")
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    lines = ["# Share of dataset scenes (%) whose most critical present agent's label exceeds each threshold", "",
             "    OMP_NUM_THREADS=1 .venv/bin/python experiments/e2e_finetune/anchor_criticality.py"
             + ("" if args.data == "data/highway-lapses" else f" --data {args.data}"), "",
             "| split / scenario | scenes | " + " | ".join(f"> {t}" for t in THRESHOLDS) + " |",
             "|---|---:|" + "---:|" * len(THRESHOLDS)]
    crit, _, _ = labels(args.data, "nominal-train")
    lines.append(row("nominal-train (the anchor's states)", crit))
    crit, scenario, step = labels(args.data, "adversarial-val")
    for index in scenario.unique().tolist():
        for phase, keep in (("early", step < EARLY), ("later", step >= EARLY)):
            chosen = (scenario == index) & keep
            lines.append(row(f"adversarial-val {SCENARIOS[index]} {phase}", crit[chosen]))
    text = "\n".join(lines) + "\n"
    if args.out:
        Path(args.out).write_text(text)
    print(text, end="")


if __name__ == "__main__":
    main()
