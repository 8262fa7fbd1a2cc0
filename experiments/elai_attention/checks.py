"""Two sanity checks of ``focalad-rl attention`` on the shipped checkpoints (closed-loop protocol, difficulty 1.0).

1. Same backbone, same α: while the PPO checkpoint drives, the pretrained network is run on the very same
   observation; ELAI's topk_index, topk_valid and alpha must be equal (the PPO checkpoint's backbone is the
   pretrained one, byte for byte; only its head changes what is executed).
2. Lane changes, counted without the plan: the number of decisions at which the ego's simulator lane differs from
   the one at the previous decision, per checkpoint (the attention command reports no lane-change decisions for
   the pretrained and no-ELAI checkpoints; this says whether their egos really never change lanes).

    .venv/bin/python experiments/elai_attention/checks.py --episodes 20
"""

from __future__ import annotations

import argparse
import json

import torch

from focalad_rl import scene as S
from focalad_rl.evaluation.closed_loop import SUITES, EpisodeJob, held_out_seeds, play_episode
from focalad_rl.evaluation.policies import FocalADPolicy

KEYS = ("topk_index", "topk_valid", "alpha")


def same_alpha(episodes: int) -> dict:
    ppo = FocalADPolicy("pretrained/focalad-highway-ppo")
    pretrained = FocalADPolicy("pretrained/focalad-highway")
    decisions = mismatches = 0

    def observe(obs, info, action, env):
        nonlocal decisions, mismatches
        with torch.no_grad():
            theirs = pretrained.model(S.scene_from_observation(obs).unsqueeze(0))
        decisions += 1
        mismatches += not all(torch.equal(ppo.last_output[k], theirs[k]) for k in KEYS)

    for scenario in SUITES["adversarial"]:
        for i, seed in enumerate(held_out_seeds(episodes)):
            play_episode(ppo, EpisodeJob(0, scenario, seed, i, 1.0, 15.0), on_decision=observe)
    return {"decisions": decisions, "mismatches": mismatches}


def lane_changes(checkpoint: str, episodes: int) -> dict:
    policy = FocalADPolicy(checkpoint)
    counts = {}
    for scenario in SUITES["adversarial"]:
        changes, last = 0, None

        def observe(obs, info, action, env):
            nonlocal changes, last
            lane = env.unwrapped.vehicle.lane_index
            changes += last is not None and lane != last
            last = lane

        for i, seed in enumerate(held_out_seeds(episodes)):
            last = None
            play_episode(policy, EpisodeJob(0, scenario, seed, i, 1.0, 15.0), on_decision=observe)
        counts[scenario] = changes
    return counts


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args()
    torch.set_num_threads(1)
    out = {"episodes_per_scenario": args.episodes, "difficulty": 1.0, "same_backbone_same_alpha": same_alpha(args.episodes),
           "ego_lane_changes": {c: lane_changes(f"pretrained/{c}", args.episodes)
                                for c in ("focalad-highway", "focalad-highway-ppo", "sparsedrive-highway")}}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
