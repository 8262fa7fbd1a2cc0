"""Can a lane change escape the tailgate scenario? The pretrained planner with one scripted lane change.

    .venv/bin/python experiments/finetune_recipes/tailgate_escape.py --episodes 12 --out experiments/finetune_recipes/results/tailgate_escape.json

For each held-out tailgate episode (seeds 500000+, difficulty 1.0) the pretrained planner first drives it
unchanged; where it fails, the episode is replayed once per (direction, decision d) with a lane change to the
left or right held for decisions d and d + 1 (``PlanRefinement(lane_change=True)``'s shift, skipped where the
map has no such lane), for every d before the failing decision. An episode is escapable when at least one of
those replays reaches the time limit. This is what a lane-changing policy could learn; acceleration alone
(the shipped recipe) fails 97.5–100% of these episodes.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym
import torch

import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids)
from focalad_rl import scene as S
from focalad_rl.algos.actor import make_actor_critic
from focalad_rl.checkpoint import load_checkpoint
from focalad_rl.evaluation.closed_loop import HELD_OUT_SEED_BASE
from focalad_rl.model.head_spec import HeadSpec
from focalad_rl.model.refinement import LANE_KEY, LANE_OPTIONS


def play(actor_critic, seed: int, difficulty: float, change_at: int | None, lane: int) -> int | None:
    """The decision at which the episode fails (None: it reached the time limit)."""
    env = gym.make(S.env_id("tailgate"), config={"duration": 15.0, "difficulty": difficulty})
    obs, _ = env.reset(seed=seed)
    decision = 0
    while True:
        cached = actor_critic.backbone(S.scene_from_observation(obs).unsqueeze(0))
        chosen = lane if change_at is not None and change_at <= decision < change_at + 2 else 0
        if chosen and not bool(cached[LANE_KEY][0, chosen]):
            chosen = 0
        action = actor_critic.refinement.waypoints(cached["plan_traj"], torch.tensor([[float(chosen), 0.0]]))[0]
        obs, _, terminated, truncated, _ = env.step(action.numpy())
        if terminated:
            return decision
        if truncated:
            return None
        decision += 1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default="pretrained/focalad-highway")
    parser.add_argument("--episodes", type=int, default=12)
    parser.add_argument("--difficulty", type=float, default=1.0)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    torch.set_num_threads(1)
    model, _, _ = load_checkpoint(args.checkpoint)
    actor_critic = make_actor_critic(model, HeadSpec(lane_change=True))  # a fresh head: exactly the pretrained plan
    episodes = []
    for seed in range(HELD_OUT_SEED_BASE, HELD_OUT_SEED_BASE + args.episodes):
        fails_at = play(actor_critic, seed, args.difficulty, None, 0)
        escapes = {}
        if fails_at is not None:
            for lane in (1, 2):
                escapes[LANE_OPTIONS[lane]] = [d for d in range(max(fails_at, 1))
                                               if play(actor_critic, seed, args.difficulty, d, lane) is None]
        escapable = fails_at is None or any(escapes.values())
        episodes.append({"seed": seed, "fails_at_decision": fails_at, "escaping_changes": escapes,
                         "escapable": escapable})
        print(f"seed {seed}: fails at decision {fails_at}, escaping change decisions {escapes}", flush=True)
    result = {"checkpoint": args.checkpoint, "difficulty": args.difficulty, "episodes": episodes,
              "failed": sum(e["fails_at_decision"] is not None for e in episodes),
              "escapable": sum(e["escapable"] for e in episodes)}
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"pretrained fails {result['failed']} of {len(episodes)}; a lane change escapes {result['escapable']}")


if __name__ == "__main__":
    main()
