"""Does a planner brake for a close leader on its own training data, and which part fails: the modes or the
mode classifier? (experiments/superseded-2026-12-15/copycat.md)

    .venv/bin/python experiments/superseded-2026-12-15/plan_mode_diagnosis.py pretrained/focalad-highway data/highway-lapses

Takes the training samples whose nearest in-lane agent ahead is closer than ``--gap`` m (the first ``--limit``)
and prints one JSON line with ``brake_m`` = 3 s of constant velocity minus the 3 s plan point (m, positive =
slowing down) for: the expert's label, the argmax-logit mode (what the policy executes), the oracle mode (the
mode closest to the label, what winner-takes-all trains), the probability-weighted mean of the modes, and the
argmax mode again with that leader moved to 40 m ahead; plus how often argmax picks the oracle mode.
"""

from __future__ import annotations

import argparse
import json

import torch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("data")
    parser.add_argument("--split", default="nominal-train")
    parser.add_argument("--gap", type=float, default=20.0)
    parser.add_argument("--limit", type=int, default=400)
    args = parser.parse_args()

    from focalad_rl.checkpoint import load_checkpoint
    from focalad_rl.data import load_split

    torch.set_num_threads(1)
    model, _, _ = load_checkpoint(args.checkpoint)
    model.eval()
    data = load_split(args.data, args.split)
    now, valid = data["agents"][:, :, -1], data["agents_valid"][:, :, -1]
    in_lane = valid & (now[..., 1].abs() < 2.0) & (now[..., 0] > 0)
    ahead = torch.where(in_lane, now[..., 0], torch.full_like(now[..., 0], float("inf")))
    gap, lead = ahead.min(dim=1)
    rows = torch.nonzero(gap < args.gap).squeeze(1)[: args.limit]
    scenes = data[rows]
    speed, label = scenes["ego_status"][:, 0], scenes["ego_future"][:, -1, 0]
    moved = scenes.clone()
    shift = torch.zeros_like(moved["agents"])
    shift[torch.arange(len(rows)), lead[rows], :, 0] = 40.0 - gap[rows, None]
    moved["agents"] = moved["agents"] + shift
    with torch.no_grad():
        out, out_moved = model(scenes), model(moved)
    pick = torch.arange(len(rows))
    modes_x3s = out["plan_traj"][..., -1, 0]  # [n, Kp]
    argmax = out["plan_logits"].argmax(-1)
    oracle = (out["plan_traj"][..., 0] - scenes["ego_future"][:, None, :, 0]).abs().mean(-1).argmin(-1)
    weighted = (out["plan_logits"].softmax(-1) * modes_x3s).sum(-1)
    moved_x3s = out_moved["plan_traj"][pick, out_moved["plan_logits"].argmax(-1), -1, 0]

    def brake(x3s: torch.Tensor) -> float:
        return round(float((3.0 * speed - x3s).mean()), 3)

    print(json.dumps({"checkpoint": args.checkpoint, "data": args.data, "samples": len(rows), "gap_below_m": args.gap,
                      "brake_m": {"expert_label": brake(label), "argmax_mode": brake(modes_x3s[pick, argmax]),
                                  "oracle_mode": brake(modes_x3s[pick, oracle]),
                                  "probability_weighted": brake(weighted),
                                  "argmax_mode_lead_moved_to_40m": brake(moved_x3s)},
                      "argmax_is_oracle": round(float((argmax == oracle).float().mean()), 3)}))


if __name__ == "__main__":
    main()
