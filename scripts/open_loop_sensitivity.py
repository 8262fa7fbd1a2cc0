"""How open-loop L2 moves with the refinement: the plan with a constant acceleration, and each head's own plan
with its mode and its acceleration taken apart.

    .venv/bin/python scripts/open_loop_sensitivity.py pool-s0=runs/finetune/issue15/E-s0/checkpoints/last \
        --data data/highway-lapses --split nominal-val --out docs/results/finetune/open_loop_sensitivity.json

For the first checkpoint's backbone (the same frozen backbone in every fine-tuned checkpoint): nominal-val L2
(stp3 average, m) of the pretrained plan moved by a constant acceleration of each of :data:`CONSTANTS` m/s²
(``refine_plan``: acting over the first second, held after). For every checkpoint: L2 of the pretrained plan, of
the head's mode choice alone, of the head's mean acceleration alone, and of both (what ``evaluate --open-loop``
scores), and how many scenes the head's mode argmax differs in.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from focalad_rl.checkpoint import load_checkpoint, load_refinement
from focalad_rl.data.dataset import open_split
from focalad_rl.metrics import planning_errors, planning_sums
from focalad_rl.model.refinement import executed_waypoints

CONSTANTS = (-0.2, -0.1, -0.05, -0.02, 0.0, 0.02, 0.05, 0.1)  # m/s²
BATCH = 256


def l2(sums) -> float:
    return float(sums.metrics("stp3")["l2_avg"])


@torch.inference_mode()
def sensitivity(checkpoint: str, data: str, split: str, constants: bool) -> dict:
    model, info, extra = load_checkpoint(checkpoint)
    head = load_refinement(model, info, extra)
    if head is None:
        raise SystemExit(f"{checkpoint}: no refinement head (not a fine-tuned checkpoint)")
    model.eval()
    scenes = open_split(data, split)
    totals: dict[str, object] = {}
    mode_changed = 0
    for start in range(0, len(scenes), BATCH):
        batch = scenes[torch.arange(start, min(start + BATCH, len(scenes)))]
        out = model(batch)
        mode, lane, refinement = head.split_choice(head.distribution(out, batch).deterministic)
        pretrained_mode = out["plan_logits"].argmax(-1)
        mode_changed += int((mode != pretrained_mode).sum())
        zero = torch.zeros_like(refinement)
        plans = {"pretrained": (pretrained_mode, zero, None), "head_mode_only": (mode, zero, lane),
                 "head_acceleration_only": (pretrained_mode, refinement, None), "head": (mode, refinement, lane)}
        if constants:
            plans |= {f"constant_{c:+.2f}": (pretrained_mode, torch.full_like(refinement, c), None)
                      for c in CONSTANTS}
        for name, (m, r, lane_choice) in plans.items():
            waypoints = executed_waypoints(out["plan_traj"], m, r, head.dims, lane_choice).reshape(len(m), -1, 2)
            sums = planning_sums(planning_errors(waypoints, batch["ego_future"], batch["ego_future_valid"],
                                                 batch["agents_future"], batch["agents_future_valid"]))
            totals[name] = sums if name not in totals else totals[name] + sums
    return {"checkpoint": checkpoint, "split": split, "scenes": len(scenes), "mode_changed": mode_changed,
            "l2_avg": {name: l2(sums) for name, sums in totals.items()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", metavar="LABEL=CHECKPOINT")
    parser.add_argument("--data", default="data/highway-lapses")
    parser.add_argument("--split", default="nominal-val")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    torch.set_num_threads(1)
    result = {}
    for i, spec in enumerate(args.checkpoints):
        label, _, checkpoint = spec.partition("=")
        result[label] = stats = sensitivity(checkpoint, args.data, args.split, constants=i == 0)
        print(label, stats["mode_changed"], "mode changes;",
              ", ".join(f"{k} {v:.4f}" for k, v in stats["l2_avg"].items()))
    args.out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
