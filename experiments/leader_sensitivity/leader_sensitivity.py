"""Does the plan respond to its leader? Issue #13's guard, as one JSON line.

    .venv/bin/python experiments/leader_sensitivity/leader_sensitivity.py --checkpoint pretrained/focalad-highway \
        --data data/highway-lapses [--split nominal-val] [--scenes 200]

Three numbers:

* ``model_shortening_m``: on real validation scenes with every in-lane agent ahead removed, a leader is placed in
  the ego's lane closing at 5 m/s, 40 m and then 10 m ahead (bumper gap); the mean shortening of the executed
  (argmax) plan's 3 s point, m;
* ``expert_shortening_m``: the same contrast in the expert's labels: mean 3 s displacement of samples whose
  in-lane leader closes at 3-7 m/s 35-45 m ahead minus that of samples with it 5-15 m ahead, both relative to the
  ego's own speed × 3 s (so different speeds compare), with the sample counts;
* ``leader_recall``: ELAI's top-k recall of the in-lane leader within 60 m over the whole split.

Target: model_shortening ≥ ½ expert_shortening and leader_recall ≥ 0.95.
"""

from __future__ import annotations

import argparse
import json

import torch

from focalad_rl.checkpoint import load_checkpoint
from focalad_rl.data.dataset import open_split
from focalad_rl.evaluation.open_loop import evaluate_open_loop
from focalad_rl.lane_relation import LANE_HALF_WIDTH, in_lane_leader, lane_geometry
from focalad_rl.scene import HISTORY_FRAMES, PLAN_STEPS, POLICY_DT

CLOSING = 5.0  # m/s
NEAR, FAR = 10.0, 40.0  # m bumper gaps of the placed leader
HORIZON = PLAN_STEPS * POLICY_DT  # 3 s


def place_leader(batch, gap: float, closing: float = CLOSING):
    """A copy of ``batch`` without in-lane agents ahead and with one leader ``gap`` m ahead in the ego's lane
    (slot 0), ``closing`` m/s slower than the ego, on a straight 4-frame history."""
    scene = batch.clone()
    agents, valid = scene["agents"], scene["agents_valid"]
    ego_length = scene["ego_hist"][:, -1, 6]
    dy, _, _ = lane_geometry(agents[:, :, -1], scene["ego_status"], ego_length)
    ahead = valid[:, :, -1] & (agents[:, :, -1, 0] > 0) & (dy.abs() < LANE_HALF_WIDTH + 1.0)
    valid[ahead] = False
    agents[ahead] = 0.0
    speed = scene["ego_status"][:, 0]
    x_now = gap + (5.0 + ego_length) / 2
    y = -scene["ego_status"][:, 3]
    t = (torch.arange(HISTORY_FRAMES) - (HISTORY_FRAMES - 1)) * POLICY_DT  # -1.5 … 0 s
    vx = speed - closing
    agents[:, 0] = 0.0
    agents[:, 0, :, 0] = x_now[:, None] + vx[:, None] * t  # frames are in the current ego frame: absolute motion
    agents[:, 0, :, 1] = y[:, None]
    agents[:, 0, :, 2] = 1.0
    agents[:, 0, :, 4] = vx[:, None]
    agents[:, 0, :, 6], agents[:, 0, :, 7] = 5.0, 2.0
    valid[:, 0] = True
    return scene


def plan_end(model, scene) -> torch.Tensor:
    with torch.no_grad():
        out = model(scene)
    best = out["plan_logits"].argmax(-1)
    return out["plan_traj"][torch.arange(len(best)), best, -1, 0]


def expert_contrast(data) -> dict:
    """Mean 3 s displacement deficit (speed × 3 s − x at 3 s) of samples with a closing leader far vs near."""
    batch = data[torch.arange(len(data))]
    agents_now, present = batch["agents"][:, :, -1], batch["agents_valid"][:, :, -1]
    ego_length = batch["ego_hist"][:, -1, 6]
    leader = in_lane_leader(agents_now, present, batch["ego_status"], ego_length)
    _, gap, relative = lane_geometry(agents_now, batch["ego_status"], ego_length)
    has = leader.any(-1) & batch["ego_future_valid"][:, -1]
    index = leader.float().argmax(-1)
    rows = torch.arange(len(index))
    gap, closing = gap[rows, index], -relative[rows, index]
    deficit = batch["ego_status"][:, 0] * HORIZON - batch["ego_future"][:, -1, 0]
    closing_ok = has & (closing >= CLOSING - 2) & (closing <= CLOSING + 2)
    near = closing_ok & (gap >= NEAR - 5) & (gap <= NEAR + 5)
    far = closing_ok & (gap >= FAR - 5) & (gap <= FAR + 5)
    if not near.any() or not far.any():
        return {"expert_shortening_m": None, "near_samples": int(near.sum()), "far_samples": int(far.sum())}
    return {"expert_shortening_m": float(deficit[near].mean() - deficit[far].mean()),
            "near_samples": int(near.sum()), "far_samples": int(far.sum())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--data", required=True)
    parser.add_argument("--split", default="nominal-val")
    parser.add_argument("--expert-split", default="nominal-train", help="where the expert's contrast is measured")
    parser.add_argument("--scenes", type=int, default=200)
    args = parser.parse_args()
    torch.set_num_threads(1)
    model, _, _ = load_checkpoint(args.checkpoint)
    data = open_split(args.data, args.split, verify=False)
    batch = data[torch.arange(min(args.scenes, len(data)))]
    shortening = plan_end(model, place_leader(batch, FAR)) - plan_end(model, place_leader(batch, NEAR))
    scored = evaluate_open_loop(model, data, 256, "cpu", source=args.checkpoint)
    line = {"checkpoint": args.checkpoint, "use_elai": model.config.use_elai, "split": args.split,
            "scenes": len(shortening),
            "model_shortening_m": float(shortening.mean()), "closing_mps": CLOSING, "near_m": NEAR, "far_m": FAR,
            **expert_contrast(open_split(args.data, args.expert_split, verify=False)),
            "leader_recall": scored["leader_recall"], "leaders": scored["leaders"]}
    expert = line["expert_shortening_m"]
    line["meets_sensitivity"] = expert is not None and line["model_shortening_m"] >= 0.5 * expert
    line["meets_recall"] = bool(line["leader_recall"] >= 0.95)  # nan (no leader seen) compares False
    print(json.dumps(line))


if __name__ == "__main__":
    main()
