"""What a fine-tuned head does on a dataset split: its mean acceleration and its lane choice, scene by scene.

    .venv/bin/python experiments/finetune_recipes/refinement_stats.py pool-s0=pretrained/focalad-highway-ppo \
        lane-s0=runs/finetune/issue15/C-s0/checkpoints/last --data data/highway-lapses --split nominal-val \
        --out experiments/finetune_recipes/results/refinement_nominal_val.json

Open loop scores the executed plan, so this is why a fine-tuned checkpoint's open-loop L2 moves: the deterministic
refinement (the head's mean acceleration, m/s²) and the argmax lane on every scene of the split. Prints and
writes the mean, standard deviation and 5/25/50/75/95% quantiles of the acceleration, and the share of scenes
where the head would change lane, and the mean acceleration per scenario of the scenes' episodes (and over the
scenes where a lane right of the ego ends within the map before the ego's own: an on-ramp, ``lane_reach``).

With ``--open-loop`` (issue #15: why the fine-tuned heads miss the open-loop target) each checkpoint also gets
nominal-val L2 (stp3 average, m) of the pretrained plan, of the head's mode choice alone, of its mean acceleration
alone and of both (what ``evaluate --open-loop`` scores), and the number of scenes whose mode argmax the head
changes; the first checkpoint also gets the pretrained plan moved by each constant acceleration of
:data:`CONSTANTS` (``refine_plan``: over the first second, held after; every fine-tuned checkpoint has the same
frozen backbone):

    .venv/bin/python experiments/finetune_recipes/refinement_stats.py pool-s0=runs/finetune/issue15/E-s0/checkpoints/last \
        pool-s1=runs/finetune/issue15/E-s1/checkpoints/last pool-s2=runs/finetune/issue15/E-s2/checkpoints/last \
        --open-loop --out experiments/finetune_recipes/results/open_loop_sensitivity.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from focalad_rl.checkpoint import load_checkpoint, load_refinement
from focalad_rl.data.dataset import open_split
from focalad_rl.metrics import planning_errors, planning_sums
from focalad_rl.model.refinement import executed_waypoints, lane_reach
from focalad_rl.scene import SCENARIOS

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


def fine_tuned(checkpoint: str):
    """(backbone in eval mode, refinement head) of a fine-tuned checkpoint; exits naming it if it has no head."""
    model, info, extra = load_checkpoint(checkpoint)
    head = load_refinement(model, info, extra)
    if head is None:
        raise SystemExit(f"{checkpoint}: no refinement head (not a fine-tuned checkpoint)")
    return model.eval(), head


@torch.inference_mode()
def refinement_stats(checkpoint: str, data: str, split: str, batch_size: int = 256) -> dict:
    model, head = fine_tuned(checkpoint)
    scenes = open_split(data, split)
    accelerations, lanes, scenarios, ramps = [], [], [], []
    for start in range(0, len(scenes), batch_size):
        batch = scenes[torch.arange(start, min(start + batch_size, len(scenes)))]
        choice = head.distribution(model(batch), batch).deterministic
        _, lane, refinement = head.split_choice(choice)
        if "acceleration" in head.dims:
            accelerations.append(refinement[:, head.dims.index("acceleration")])
        lanes.append(lane if lane is not None else torch.zeros(len(choice), dtype=torch.long))
        scenarios.append(batch["meta"]["scenario"])
        reach = lane_reach(batch["map"], batch["map_valid"], batch["ego_status"])
        ramps.append((reach[:, 1] > 0) & (reach[:, 4] < reach[:, 2]))  # a lane right of the ego ends before its own
    acceleration, lane = torch.cat(accelerations), torch.cat(lanes)
    scenario, ramp = torch.cat(scenarios), torch.cat(ramps)
    by_scenario = {}
    for index, name in enumerate(SCENARIOS):
        for label, chosen in ((name, scenario == index), (f"{name}, ramp ending in view", (scenario == index) & ramp)):
            if chosen.any():
                by_scenario[label] = {"scenes": int(chosen.sum()), "acceleration_mean": float(acceleration[chosen].mean())}
    return {"checkpoint": checkpoint, "split": split, "scenes": len(acceleration), "by_scenario": by_scenario,
            "acceleration_mean": float(acceleration.mean()), "acceleration_std": float(acceleration.std()),
            "acceleration_quantiles": dict(zip(map(str, QUANTILES),
                                               torch.quantile(acceleration, torch.tensor(QUANTILES)).tolist())),
            "lane_change_share": float((lane != 0).float().mean())}


CONSTANTS = (-0.2, -0.1, -0.05, -0.02, 0.0, 0.02, 0.05, 0.1)  # m/s²


def l2(sums) -> float:
    return float(sums.metrics("stp3")["l2_avg"])


@torch.inference_mode()
def open_loop_decomposition(checkpoint: str, data: str, split: str, constants: bool, batch_size: int = 256
                            ) -> dict:
    model, head = fine_tuned(checkpoint)
    scenes = open_split(data, split)
    totals: dict[str, object] = {}
    mode_changed = 0
    for start in range(0, len(scenes), batch_size):
        batch = scenes[torch.arange(start, min(start + batch_size, len(scenes)))]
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
    return {"mode_changed": mode_changed, "l2_avg": {name: l2(sums) for name, sums in totals.items()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", metavar="LABEL=CHECKPOINT")
    parser.add_argument("--data", default="data/highway-lapses")
    parser.add_argument("--split", default="nominal-val")
    parser.add_argument("--open-loop", action="store_true", help="also take open-loop L2 apart (see above)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    torch.set_num_threads(1)
    result = {}
    for i, spec in enumerate(args.checkpoints):
        label, _, checkpoint = spec.partition("=")
        result[label] = stats = refinement_stats(checkpoint, args.data, args.split)
        print(f"{label}: {stats['scenes']} scenes, acceleration {stats['acceleration_mean']:+.2f} ± "
              f"{stats['acceleration_std']:.2f} m/s², lane changes {100 * stats['lane_change_share']:.1f}%")
        print("  " + ", ".join(f"{k} {v['acceleration_mean']:+.3f}" for k, v in stats["by_scenario"].items()))
        if args.open_loop:
            stats |= open_loop_decomposition(checkpoint, args.data, args.split, constants=i == 0)
            print(f"  {stats['mode_changed']} mode changes; L2 "
                  + ", ".join(f"{k} {v:.4f}" for k, v in stats["l2_avg"].items()))
    args.out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
