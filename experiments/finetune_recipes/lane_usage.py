"""What a policy learned to prefer: lane changes and failures per scenario, on the standard suite's episodes.

    .venv/bin/python experiments/finetune_recipes/lane_usage.py ppo-s0=runs/finetune/issue15/C-s0/checkpoints/last \
        accel-s0=runs/finetune/issue15/A-s0/checkpoints/last --difficulty 1.0 --episodes 20 \
        --out experiments/finetune_recipes/results/lane_usage_d1.0.json

Each policy (``LABEL=`` a checkpoint, or any word ``focalad-rl evaluate --baselines`` accepts) plays the first ``--episodes``
held-out episodes (seeds 500000+) of every scenario in this process. A lane change is counted whenever the ego's
lane (highway-env's ``vehicle.lane_index``) differs from the one it had at the previous decision. Writes per
scenario: episodes, failures (any ending but the time limit), decisions, lane changes per episode and the share
of episodes with at least one; prints a markdown table.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym

import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids)
from focalad_rl.evaluation.closed_loop import HELD_OUT_SEED_BASE, SUITES
from focalad_rl.evaluation.policies import policy_from_spec
from focalad_rl.scene import env_id


def lane_usage(policy, scenario: str, episodes: int, difficulty: float, duration: float) -> dict:
    """Failures and lane changes of ``policy`` over ``episodes`` held-out episodes of ``scenario``."""
    env = gym.make(env_id(scenario), config={**policy.env_config, "difficulty": difficulty, "duration": duration})
    failures = changes = decisions = changed_episodes = 0
    for episode in range(episodes):
        obs, _ = env.reset(seed=HELD_OUT_SEED_BASE + episode)
        lane = env.unwrapped.vehicle.lane_index
        episode_changes, terminated, truncated = 0, False, False
        while not (terminated or truncated):
            action = policy.act(obs, env) if getattr(policy, "privileged", False) else policy.act(obs)
            obs, _, terminated, truncated, _ = env.step(action)
            decisions += 1
            now = env.unwrapped.vehicle.lane_index
            episode_changes += now != lane
            lane = now
        failures += bool(terminated)
        changes += episode_changes
        changed_episodes += episode_changes > 0
    return {"episodes": episodes, "failures": failures, "decisions": decisions, "lane_changes": changes,
            "changes_per_episode": changes / episodes, "episodes_with_change": changed_episodes / episodes}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policies", nargs="+", metavar="LABEL=POLICY")
    parser.add_argument("--difficulty", type=float, default=1.0)
    parser.add_argument("--duration", type=float, default=15.0)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    scenarios = [*SUITES["nominal"], *SUITES["adversarial"]]
    result = {"difficulty": args.difficulty, "duration": args.duration, "episodes": args.episodes,
              "seed_base": HELD_OUT_SEED_BASE, "policies": {}}
    for spec in args.policies:
        policy = policy_from_spec(spec)
        result["policies"][policy.name] = {s: lane_usage(policy, s, args.episodes, args.difficulty, args.duration)
                                     for s in scenarios}
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"| policy | {' | '.join(scenarios)} |")
    print(f"|---|{'---:|' * len(scenarios)}")
    for label, rows in result["policies"].items():
        cells = [f"{r['changes_per_episode']:.2f} ({r['failures']}/{r['episodes']} fail)" for r in rows.values()]
        print(f"| {label} | {' | '.join(cells)} |")
    print(f"\nlane changes per episode (failures / episodes), difficulty {args.difficulty}, seeds "
          f"{HELD_OUT_SEED_BASE}+")


if __name__ == "__main__":
    main()
