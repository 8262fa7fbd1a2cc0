"""Does ELAI attend to the car behind in the next lanes? α mass and top-k recall on dataset samples.

For each checkpoint and split: over the samples with at least one such car (``lane_relation.adjacent_rear``: the
nearest car behind in each next lane, within 30 m), the α mass ELAI gives those cars (summed over them), the share
of them in its top-k, and, for comparison, the α mass on the in-lane leader. Open loop, on the dataset's recorded
scenes (no policy drives), so a network that never changes lane is measured as well as one that does.

    .venv/bin/python experiments/e2e_finetune/rear_attention.py pretrained/focalad-highway \
        runs/pretrain/focalad-rear/checkpoints/last --out experiments/e2e_finetune/results/rear_attention.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from focalad_rl.checkpoint import load_checkpoint
from focalad_rl.data.dataset import open_split
from focalad_rl.lane_relation import adjacent_rear, in_lane_leader
from focalad_rl.model.elai import topk_weights

CHUNK = 512  # samples per forward pass


@torch.no_grad()
def measure(checkpoint: str, data: str, split: str, samples: int) -> dict[str, float]:
    model = load_checkpoint(checkpoint)[0].eval()
    scenes = open_split(data, split, verify=False)
    n = min(samples, len(scenes))
    sums = {"rear_alpha": 0.0, "rear_in_topk": 0.0, "rear_cars": 0.0, "rear_samples": 0.0,
            "leader_alpha": 0.0, "leader_samples": 0.0}
    for start in range(0, n, CHUNK):
        batch = scenes[torch.arange(start, min(start + CHUNK, n))]
        out = model(batch)
        agents_now, ego_now = batch["agents"][..., -1, :], batch["ego_hist"][..., -1, :]
        present, status = batch["agents_valid"][..., -1], batch["ego_status"]
        rear = adjacent_rear(agents_now, present, status, ego_now[..., 6])
        leader = in_lane_leader(agents_now, present, status, ego_now[..., 6])
        weight = topk_weights(out["topk_index"], out["alpha"] * out["topk_valid"], rear.shape[-1])  # [B, N]
        chosen = torch.zeros_like(rear).scatter(1, out["topk_index"], out["topk_valid"].bool())
        has_rear, has_leader = rear.any(-1), leader.any(-1)
        sums["rear_alpha"] += float((weight * rear).sum(-1)[has_rear].sum())
        sums["rear_in_topk"] += float((chosen & rear).sum())
        sums["rear_cars"] += float(rear.sum())
        sums["rear_samples"] += float(has_rear.sum())
        sums["leader_alpha"] += float((weight * leader).sum(-1)[has_leader].sum())
        sums["leader_samples"] += float(has_leader.sum())
    return {"samples": n, "samples_with_rear": int(sums["rear_samples"]),
            "rear_alpha": sums["rear_alpha"] / max(sums["rear_samples"], 1.0),
            "rear_topk_recall": sums["rear_in_topk"] / max(sums["rear_cars"], 1.0),
            "leader_alpha": sums["leader_alpha"] / max(sums["leader_samples"], 1.0)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", help="[NAME=]checkpoint directory")
    parser.add_argument("--data", default="data/highway-lapses")
    parser.add_argument("--splits", nargs="+", default=["nominal-val", "adversarial-val"])
    parser.add_argument("--samples", type=int, default=4096, help="first samples of each split")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    result = {"data": args.data, "checkpoints": {}}
    print("| checkpoint | split | samples with a rear car | α on the rear cars | rear cars in top-k | α on the leader |")
    print("|---|---|---:|---:|---:|---:|")
    for spec in args.checkpoints:
        name, _, path = spec.rpartition("=")
        name = name or Path(path).name
        result["checkpoints"][name] = {"path": path}
        for split in args.splits:
            m = measure(path, args.data, split, args.samples)
            result["checkpoints"][name][split] = m
            print(f"| {name} | {split} | {m['samples_with_rear']} / {m['samples']} | {m['rear_alpha']:.3f} | "
                  f"{m['rear_topk_recall']:.3f} | {m['leader_alpha']:.3f} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
