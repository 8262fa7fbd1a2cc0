"""How well a learned gap reading (``ppo.head.learned_gaps``) sees the side-lane gaps, on dataset scenes no update
read, beside the simplest baseline: the mean gaps of nominal-train.

    .venv/bin/python experiments/e2e_finetune/gap_reading.py runs/finetune/e2e-study/named/e2e-gaps-s1 ... \
        [--data data/highway-lapses] [--splits adversarial-val nominal-val] [--out results/gap_reading.md]

Per checkpoint and split: the mean absolute error of the predicted gap (m) and closing speed (m/s) of the nearest
car ahead and behind in the ego's and each next lane, and what the lane-safety rule (``refinement.safe_lanes``)
would decide on the prediction against the truth, over the side lanes the map offers: how often it calls a lane
safe that is not (a miss: the change the rule exists to stop) and unsafe that is safe.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from focalad_rl.algos.actor import backbone_outputs
from focalad_rl.checkpoint import load_checkpoint, load_refinement
from focalad_rl.data.dataset import open_split
from focalad_rl.lane_relation import GAP_LANES, GAP_SCALE, RELATIVE_SPEED_SCALE
from focalad_rl.model.refinement import GAP_KEY, LANE_KEY, safe_lanes, with_scene_inputs

CHUNK = 512  # scenes per forward
BASELINE_SAMPLES = 4096  # nominal-train scenes the mean-gap baseline is fitted on
#: how each of the 12 gap numbers reads in physical units: (lane, side, what) and its scale
COLUMNS = [(lane, side, what) for lane, _ in GAP_LANES for side in ("front", "rear") for what in ("gap", "closing")]
SCALES = torch.tensor([GAP_SCALE if what == "gap" else RELATIVE_SPEED_SCALE for *_, what in COLUMNS])


def load(checkpoint: Path):
    """(FocalAD, its refinement head) of a checkpoint whose head has a learned gap reading."""
    model, info, extra = load_checkpoint(checkpoint)
    head = load_refinement(model, info, extra)
    if head is None or not head.learned_gaps:
        raise SystemExit(f"{checkpoint}: its head has no learned gap reading (ppo.head.learned_gaps)")
    return model, head


@torch.no_grad()
def readings(network, scenes) -> tuple[torch.Tensor | None, torch.Tensor, torch.Tensor]:
    """(predicted [N, 12] or None without a ``network`` (model, head), true [N, 12], lane_available [N, 3])
    over ``scenes``."""
    model, head = network if network is not None else (None, None)
    predicted, true, available = [], [], []
    for start in range(0, len(scenes), CHUNK):
        batch = scenes[torch.arange(start, min(start + CHUNK, len(scenes)))]
        if model is None:
            out = with_scene_inputs({}, batch)
        else:
            out = backbone_outputs(model, batch)
            predicted.append(head.predicted_gaps(out))
        true.append(out[GAP_KEY])
        available.append(out[LANE_KEY].bool())
    return (torch.cat(predicted) if predicted else None), torch.cat(true), torch.cat(available)


def scores(predicted: torch.Tensor, true: torch.Tensor, available: torch.Tensor) -> dict[str, float]:
    """MAE per group in physical units, and the rule's misses / false alarms on the offered side lanes (%)."""
    error = (predicted - true).abs() * SCALES
    out = {}
    for lane in ("own", "left", "right"):
        for what, unit in (("gap", "m"), ("closing", "m/s")):
            cols = [i for i, (name, _, kind) in enumerate(COLUMNS) if name == lane and kind == what]
            out[f"{lane} {what} ({unit})"] = float(error[:, cols].mean())
    said, truth = safe_lanes(predicted)[:, 1:], safe_lanes(true)[:, 1:]
    offered = available[:, 1:]
    unsafe, safe = offered & ~truth, offered & truth
    out["miss (%)"] = 100 * float((said & unsafe).sum()) / max(int(unsafe.sum()), 1)
    out["false alarm (%)"] = 100 * float((~said & safe).sum()) / max(int(safe.sum()), 1)
    out["unsafe side lanes"] = float(unsafe.sum())
    return out


def split_table(split: str, scenes: int, rows: list[tuple[str, dict[str, float]]]) -> list[str]:
    """Markdown lines of one split's table: a row per reading of :func:`scores`, then a blank line."""
    header = list(rows[0][1])
    lines = [f"#### {split} ({scenes} scenes)", "", "| reading | " + " | ".join(header) + " |",
             "|---|" + "---:|" * len(header)]
    lines += [f"| {name} | " + " | ".join(f"{row[k]:.2f}" if k != "unsafe side lanes" else f"{row[k]:.0f}"
                                        for k in header) + " |" for name, row in rows]
    return [*lines, ""]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", type=Path)
    parser.add_argument("--data", default="data/highway-lapses")
    parser.add_argument("--splits", nargs="+", default=["adversarial-val", "nominal-val"])
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    train = open_split(args.data, "nominal-train")
    order = torch.randperm(len(train), generator=torch.Generator().manual_seed(0))[:BASELINE_SAMPLES]
    _, train_true, _ = readings(None, train[order.sort().values])
    mean_gaps = train_true.mean(0)
    title = (f"Learned gap reading on dataset scenes no update read (`{args.data}`), beside the mean nominal-train "
             "gaps: mean absolute error and the lane-safety rule's decision on the prediction.")
    lines = [title, "",
             "    .venv/bin/python experiments/e2e_finetune/gap_reading.py " + " ".join(map(str, args.checkpoints)), ""]
    networks = {checkpoint.name: load(checkpoint) for checkpoint in args.checkpoints}
    for split in args.splits:
        scenes = open_split(args.data, split)
        rows = []
        _, true, available = readings(None, scenes)
        rows.append(("mean nominal-train gaps", scores(mean_gaps.expand_as(true), true, available)))
        for name, network in networks.items():
            predicted, _, _ = readings(network, scenes)
            rows.append((name, scores(predicted, true, available)))
        lines += split_table(split, len(scenes), rows)
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
