"""Closed loop, one decision at a time: what a lane-safety head's mask allows and what its policy then offers.

    .venv/bin/python experiments/e2e_finetune/mask_probe.py runs/finetune/e2e-study/named/e2e-gaps-safe-s1 \
        [--scenarios cut-in tailgate] [--seed 123] [--decisions 16] > results/mask_probe.txt

Per decision of one episode per scenario at difficulty 1.0 (the head's mean action executed): the lanes the map
offers, the lanes the lane-safety rule allows on the scene's gaps and on the head's prediction (``learned_gaps``),
the predicted and true left-lane gaps (gap / 30 m, closing / 10 m/s, ahead then behind), and the policy's
probability of keep, left and right. A mask that is open while a change gets no probability means the policy, not
the mask, shut the change.
"""

from __future__ import annotations

import argparse

import torch

from focalad_rl.algos.actor import SCENE_KEYS, backbone_outputs
from focalad_rl.algos.finetune_env import FinetuneEnvFactory
from focalad_rl.checkpoint import load_checkpoint, load_refinement
from focalad_rl.model.refinement import GAP_KEY, LANE_KEY, LANE_OPTIONS, lane_probabilities, safe_lanes


def bits(mask: torch.Tensor) -> str:
    return "".join("1" if bool(b) else "0" for b in mask)


def numbers(values: torch.Tensor) -> str:
    return " ".join(f"{float(v):+.2f}" for v in values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("--scenarios", nargs="+", default=["cut-in", "tailgate"])
    parser.add_argument("--seed", type=int, default=123)
    parser.add_argument("--decisions", type=int, default=16)
    args = parser.parse_args()
    model, info, extra = load_checkpoint(args.checkpoint)
    head = load_refinement(model, info, extra)
    if head is None or not head.lane_change:
        raise SystemExit(f"{args.checkpoint}: its head chooses no lane")
    model.eval()
    head.eval()
    print(f"# {args.checkpoint}, seed {args.seed}; lanes keep/left/right as 1 = offered")
    print("scenario t map rule(scene) rule(predicted) left_gaps(predicted) left_gaps(scene) "
          + " ".join(f"p({o})" for o in LANE_OPTIONS))
    for scenario in args.scenarios:
        env = FinetuneEnvFactory(f"focalad/{scenario}-v0", {"duration": args.decisions * 0.5})()
        env.set_seed(args.seed)
        td = env.reset()
        for t in range(args.decisions):
            with torch.no_grad():
                out = backbone_outputs(model, {k: td[k].unsqueeze(0) for k in SCENE_KEYS})
                predicted = head.predicted_gaps(out)[0] if head.learned_gaps else out[GAP_KEY][0]
                dist = head.distribution(out)
                probs = lane_probabilities(dist)[0]
                action = head.action(dist, out["plan_traj"], dist.deterministic)  # as evaluation acts
            print(scenario, t, bits(out[LANE_KEY][0]), bits(safe_lanes(out[GAP_KEY])[0]), bits(safe_lanes(predicted)),
                  numbers(predicted[4:8]), numbers(out[GAP_KEY][0, 4:8]), " ".join(f"{float(p):.1e}" for p in probs))
            td["action"] = action[0]
            td = env.step(td)["next"]
            if td["done"].any():
                break


if __name__ == "__main__":
    main()
