"""Is the side-lane information in FocalAD's features? A probe on a frozen network, before any RL reads it.

    OMP_NUM_THREADS=1 .venv/bin/python experiments/e2e_finetune/lane_query_probe.py pretrained/focalad-highway \
        [--data data/highway-lapses] [--train-scenes 8192] [--epochs 30] [--motion-steps 2] [--hidden 64] \
        [--out results/lane_query_probe.md]

The fits do not repeat bit for bit across thread counts: the thread count belongs to the command.

Three readings of the 12 side-lane gap numbers (``lane_relation.side_lane_gaps``), each fitted with the same smooth
L1 and Adam on nominal-train scenes, scored on adversarial-val and nominal-val as ``gap_reading.py`` scores a
trained head's reading (MAE per lane, the lane-safety rule's misses and false alarms), beside the mean gaps:

- ``head inputs``: an MLP on what the end-to-end head reads (ELAI's features, the plan, the top-k tokens and their
  motion): the reading ``ppo.head.learned_gaps`` trains today;
- ``lane query``: :class:`~focalad_rl.model.lane_query.LaneQuery` over every present agent's ``agent_features``;
- ``lane query + motion``: the same, each agent's row also holding its likeliest predicted positions at the first
  ``--motion-steps`` steps of 0.5 s (FocalAD's motion head).

The network is frozen: this says what its features hold at the pretrained weights, not what RL would make of them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from gap_reading import scores, split_table
from tensordict import TensorDict
from torch import nn

from focalad_rl import scene as S
from focalad_rl.checkpoint import load_checkpoint
from focalad_rl.data.dataset import open_split
from focalad_rl.lane_relation import NUM_GAP_FEATURES
from focalad_rl.model.lane_query import NUM_SLOTS, LaneQuery
from focalad_rl.model.refinement import FEATURE_KEYS, GAP_KEY, LANE_KEY, PLAN_SCALE, with_scene_inputs

CHUNK = 512


@torch.no_grad()
def frozen_features(model, scenes, motion_steps: int) -> dict[str, torch.Tensor]:
    """Per scene: head inputs [N, ·], agent memory [N, 16, D + 2 · motion_steps], present [N, 16], true gaps, lanes offered."""
    rows = {"head": [], "memory": [], "present": [], "true": [], "available": []}
    for start in range(0, len(scenes), CHUNK):
        batch = scenes[torch.arange(start, min(start + CHUNK, len(scenes)))]
        fields = S.with_bool_masks({k: batch[k] for k in S.OBSERVATION_KEYS})
        out = model(TensorDict(fields, batch_size=fields["agents"].shape[:1]))
        valid = out["topk_valid"].float()
        head = [*(out[k] for k in FEATURE_KEYS), (out["plan_traj"] / PLAN_SCALE).flatten(-3),
                (out["topk_tokens"] * valid[..., None]).flatten(-2), valid,
                (out["topk_motion"][..., :S.PLAN_STEPS, :] * valid[..., None, None] / PLAN_SCALE).flatten(-3)]
        best = out["motion_logits"].argmax(-1)  # [B, N]
        index = best[..., None, None, None].expand(*best.shape, 1, *out["motion_traj"].shape[-2:])
        motion = out["motion_traj"].gather(-3, index).squeeze(-3)[..., :motion_steps, :] / PLAN_SCALE
        rows["head"].append(torch.cat(head, dim=-1))
        rows["memory"].append(torch.cat([out["agent_features"], motion.flatten(-2)], dim=-1))
        rows["present"].append(out["agents_present"])
        inputs = with_scene_inputs({}, fields)
        rows["true"].append(inputs[GAP_KEY])
        rows["available"].append(inputs[LANE_KEY].bool())
    return {k: torch.cat(v) for k, v in rows.items()}


class HeadInputReading(nn.Module):
    """The learned_gaps net: two tanh layers on the head's inputs."""

    def __init__(self, width: int, hidden: int = 128):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(width, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh(),
                                 nn.Linear(hidden, NUM_GAP_FEATURES))

    def forward(self, data):
        return self.net(data["head"])


class QueryReading(nn.Module):
    """LaneQuery over the agents' memory (with or without the motion columns), then (gap, closing) per slot."""

    def __init__(self, memory_dim: int, motion_columns: int, hidden: int):
        super().__init__()
        self.width = memory_dim - motion_columns
        self.query = LaneQuery(self.width, hidden)
        self.out = nn.Linear(hidden, NUM_GAP_FEATURES // NUM_SLOTS)

    def forward(self, data):
        return self.out(self.query(data["memory"][..., :self.width], data["present"])).flatten(-2)


def fit(reading: nn.Module, train: dict[str, torch.Tensor], epochs: int, seed: int, lr: float = 1e-3,
        decay: bool = False) -> nn.Module:
    """Adam on smooth L1, minibatches of 256; ``decay``: the step falls linearly to 0 (as PPO's head's does)."""
    generator = torch.Generator().manual_seed(seed)
    optimizer = torch.optim.Adam(reading.parameters(), lr=lr)
    n = len(train["true"])
    steps = epochs * (n // 256)
    schedule = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda i: 1 - i / steps if decay else 1.0)
    for _ in range(epochs):
        order = torch.randperm(n, generator=generator)
        for start in range(0, n - 255, 256):
            rows = order[start:start + 256]
            loss = nn.functional.smooth_l1_loss(reading({k: v[rows] for k, v in train.items()}), train["true"][rows])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            schedule.step()
    return reading


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("--data", default="data/highway-lapses")
    parser.add_argument("--train-scenes", type=int, default=8192)
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--motion-steps", type=int, default=2, help="predicted positions per agent (0.5 s each)")
    parser.add_argument("--hidden", type=int, default=64, help="the lane query's width")
    parser.add_argument("--lr", type=float, default=1e-3, help="Adam step of every fit")
    parser.add_argument("--decay", action="store_true", help="the step falls linearly to 0 over the fit")
    parser.add_argument("--splits", nargs="+", default=["adversarial-val", "nominal-val"])
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    torch.manual_seed(0)
    model, _, _ = load_checkpoint(args.checkpoint)
    model.eval()
    train_split = open_split(args.data, "nominal-train")
    order = torch.randperm(len(train_split), generator=torch.Generator().manual_seed(0))[:args.train_scenes]
    train = frozen_features(model, train_split[order.sort().values], args.motion_steps)
    memory_dim = train["memory"].shape[-1]
    readings = {"head inputs": HeadInputReading(train["head"].shape[-1]),
                "lane query": QueryReading(memory_dim, 2 * args.motion_steps, args.hidden),
                "lane query + motion": QueryReading(memory_dim, 0, args.hidden)}
    for reading in readings.values():
        fit(reading, train, args.epochs, seed=0, lr=args.lr, decay=args.decay)
    mean_gaps = train["true"].mean(0)
    lines = [(f"Frozen `{args.checkpoint}`: readings of the side-lane gaps fitted on {len(train['true'])} nominal-train "
             f"scenes ({args.epochs} epochs), scored on scenes no fit read."), "",
             (f"    .venv/bin/python experiments/e2e_finetune/lane_query_probe.py {args.checkpoint} --train-scenes "
             f"{args.train_scenes} --epochs {args.epochs} --motion-steps {args.motion_steps} --hidden {args.hidden}"
              f" --lr {args.lr}" + (" --decay" if args.decay else "")),
             ""]
    for split in args.splits:
        data = frozen_features(model, open_split(args.data, split), args.motion_steps)
        rows = [("mean nominal-train gaps", scores(mean_gaps.expand_as(data["true"]), data["true"], data["available"]))]
        with torch.no_grad():
            rows += [(name, scores(reading(data), data["true"], data["available"])) for name, reading in readings.items()]
        lines += split_table(split, len(data["true"]), rows)
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
