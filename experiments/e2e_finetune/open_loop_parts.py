"""Where a fine-tune's open-loop drift comes from: the network's own plan, the head's choice, or its refinement.

    OMP_NUM_THREADS=2 .venv/bin/python experiments/e2e_finetune/open_loop_parts.py \
        runs/finetune/e2e-study/named/e2e-query-rule-s1 [...] [--split nominal-val] [--init pretrained/focalad-highway] \
        [--out experiments/e2e_finetune/results/open_loop_parts.md]

Per checkpoint, on a validation split (the test block is refused), the stp3 L2 (m, averaged over 1-3 s) of
- ``network``: the fine-tuned FocalAD's argmax-mode plan, no head (what the backbone alone now plans);
- ``choice``: the (mode, lane) the policy executes, unrefined (the head's discrete choice on that network);
- ``executed``: that choice refined by the head's mean: the plan `evaluate` scores for a fine-tuned checkpoint;
the share of samples whose executed choice is not (argmax mode, keep lane), and the executed plan's mean forward
shift from its unrefined choice at 1 s (m; ½ a t² of a mean acceleration a, so −0.01 m is a −0.02 m/s² brake),
overall and apart on the scenes with a lane beside the ego that ends inside the map (an on-ramp, as
`refinement.lane_reach` reads it) and the others. A frozen-backbone run's
``network`` is its init's.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from focalad_rl.checkpoint import load_checkpoint, load_refinement
from focalad_rl.data.dataset import open_split
from focalad_rl.metrics import planning_errors, planning_sums
from focalad_rl.model.refinement import executed_waypoints, lane_reach

PLANS = ("network", "choice", "executed")


def executed_plans(head, out, batch) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor, torch.Tensor]:
    """(mode [B], lane [B] or None, unrefined plan [B, 6, 2], executed plan [B, 6, 2]) of the deterministic choice
    of ``head`` at the network outputs ``out`` of ``batch``."""
    dist = head.distribution(out, batch)
    choice = dist.deterministic
    mode, lane, refined = head.split_choice(choice)
    plain = executed_waypoints(out["plan_traj"], mode, torch.zeros_like(refined), head.dims, lane).reshape(-1, 6, 2)
    return mode, lane, plain, head.action(dist, out["plan_traj"], choice).reshape(-1, 6, 2)


@torch.inference_mode()
def drift(model, refinement, data, batch_size: int = 256) -> dict[str, float]:
    """{plan: stp3 L2 avg (m)} for PLANS (a head-less checkpoint: ``network`` only) and ``changed`` (share)."""
    sums: dict[str, object] = {}
    changed, count = 0, len(data)
    shift = {"all": 0.0, "ramp": 0.0, "other": 0.0}
    ramps = 0
    for start in range(0, count, batch_size):
        batch = data[torch.arange(start, min(start + batch_size, count))]
        out = model(batch)
        argmax = out["plan_logits"].argmax(-1)
        plans = {"network": out["plan_traj"][torch.arange(len(batch)), argmax]}
        if refinement is not None:
            mode, lane, plans["choice"], plans["executed"] = executed_plans(refinement, out, batch)
            moved = plans["executed"][:, 1, 0] - plans["choice"][:, 1, 0]
            reach = lane_reach(batch["map"], batch["map_valid"], batch["ego_status"])  # [B, 5]
            ramp = ((reach[:, :2] > 0) & (reach[:, 3:] < 1)).any(-1)  # a side lane that ends ahead
            shift["all"] += float(moved.sum())
            shift["ramp"] += float(moved[ramp].sum())
            shift["other"] += float(moved[~ramp].sum())
            ramps += int(ramp.sum())
            changed += int(((mode != argmax) | (lane != 0 if lane is not None else False)).sum())
        for name, plan in plans.items():
            errors = planning_errors(plan, batch["ego_future"], batch["ego_future_valid"], batch["agents_future"],
                                     batch["agents_future_valid"])
            part = planning_sums(errors)
            sums[name] = part if name not in sums else sums[name] + part
    result = {name: float(total.metrics("stp3")["l2_avg"]) for name, total in sums.items()}
    result["changed"], result["ramps"] = changed / count, ramps / count
    result["shift"] = shift["all"] / count
    result["shift_ramp"] = shift["ramp"] / max(ramps, 1)
    result["shift_other"] = shift["other"] / max(count - ramps, 1)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--data", default="data/highway-lapses")
    parser.add_argument("--split", default="nominal-val")
    parser.add_argument("--init", default="pretrained/focalad-highway", help="the checkpoint the runs started from")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    if "test" in args.split:
        raise SystemExit(f"--split {args.split}: this diagnostic reads validation splits only")
    data = open_split(args.data, args.split)
    base = drift(load_checkpoint(args.init)[0], None, data)["network"]
    title = (f"# Open-loop drift by part: {args.split} ({len(data)} samples), stp3 L2 avg (m), against {args.init}'s "
             f"{base:.4f} m")
    command = ("    OMP_NUM_THREADS=2 .venv/bin/python experiments/e2e_finetune/open_loop_parts.py "
               + (f"--init {args.init} " if args.init != parser.get_default("init") else "") + " ".join(args.checkpoints))
    header = ("| checkpoint | network | choice | executed | choice ≠ (argmax, keep) | shift at 1 s (m) | ramp scenes | "
              "shift, ramp scenes | shift, others |")
    rows = [title, "", command, "", header, "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for path in args.checkpoints:
        model, info, extra = load_checkpoint(path)
        result = drift(model, load_refinement(model, info, extra), data)
        cells = " | ".join(f"{result[p]:.4f} ({100 * (result[p] / base - 1):+.1f}%)" for p in PLANS)
        rows.append(f"| {Path(path).name} | {cells} | {100 * result['changed']:.1f}% | {result['shift']:+.4f} | "
                    f"{100 * result['ramps']:.1f}% | {result['shift_ramp']:+.4f} | {result['shift_other']:+.4f} |")
        print(rows[-1], flush=True)
    text = "\n".join(rows) + "\n"
    if args.out:
        Path(args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
