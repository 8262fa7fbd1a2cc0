"""What a fine-tuned head does on a dataset split: its mean acceleration and its lane choice, scene by scene.

    .venv/bin/python scripts/refinement_stats.py pool-s0=pretrained/focalad-highway-ppo \
        lane-s0=runs/finetune/issue15/C-s0/checkpoints/last --data data/highway-lapses --split nominal-val \
        --out docs/results/finetune/refinement_nominal_val.json

Open loop scores the executed plan, so this is why a fine-tuned checkpoint's open-loop L2 moves: the deterministic
refinement (the head's mean acceleration, m/s²) and the argmax lane on every scene of the split. Prints and
writes the mean, standard deviation and 5/25/50/75/95% quantiles of the acceleration, and the share of scenes
where the head would change lane.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from focalad_rl.checkpoint import load_checkpoint, load_refinement
from focalad_rl.data.dataset import open_split

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


@torch.inference_mode()
def refinement_stats(checkpoint: str, data: str, split: str, batch_size: int = 256) -> dict:
    model, info, extra = load_checkpoint(checkpoint)
    head = load_refinement(model, info, extra)
    if head is None:
        raise SystemExit(f"{checkpoint}: no refinement head (not a fine-tuned checkpoint)")
    model.eval()
    scenes = open_split(data, split)
    accelerations, lanes = [], []
    for start in range(0, len(scenes), batch_size):
        batch = scenes[torch.arange(start, min(start + batch_size, len(scenes)))]
        choice = head.distribution(model(batch), batch).deterministic
        _, lane, refinement = head.split_choice(choice)
        if "acceleration" in head.dims:
            accelerations.append(refinement[:, head.dims.index("acceleration")])
        lanes.append(lane if lane is not None else torch.zeros(len(choice), dtype=torch.long))
    acceleration, lane = torch.cat(accelerations), torch.cat(lanes)
    return {"checkpoint": checkpoint, "split": split, "scenes": len(acceleration),
            "acceleration_mean": float(acceleration.mean()), "acceleration_std": float(acceleration.std()),
            "acceleration_quantiles": dict(zip(map(str, QUANTILES),
                                               torch.quantile(acceleration, torch.tensor(QUANTILES)).tolist())),
            "lane_change_share": float((lane != 0).float().mean())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", metavar="LABEL=CHECKPOINT")
    parser.add_argument("--data", default="data/highway-lapses")
    parser.add_argument("--split", default="nominal-val")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    torch.set_num_threads(1)
    result = {}
    for spec in args.checkpoints:
        label, _, checkpoint = spec.partition("=")
        result[label] = stats = refinement_stats(checkpoint, args.data, args.split)
        print(f"{label}: {stats['scenes']} scenes, acceleration {stats['acceleration_mean']:+.2f} ± "
              f"{stats['acceleration_std']:.2f} m/s², lane changes {100 * stats['lane_change_share']:.1f}%")
    args.out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
