"""CPU seconds per episode and per decision of the lookahead and search experts on the same episodes
(process time: less sensitive than wall time to the other jobs sharing the machine).

    .venv/bin/python experiments/search_expert/cpu_cost.py [episodes per scenario] [difficulty]
"""

from __future__ import annotations

import sys
import time

import gymnasium as gym

import focalad_rl.envs  # noqa: F401
from focalad_rl.envs.lookahead import LookaheadExpert
from focalad_rl.envs.search_expert import SearchExpert
from focalad_rl.evaluation.closed_loop import SUITES
from focalad_rl.scene import env_id

episodes = int(sys.argv[1]) if len(sys.argv) > 1 else 4
difficulty = float(sys.argv[2]) if len(sys.argv) > 2 else 1.0
print("| planner | episodes | decisions | failures | CPU s / episode | CPU ms / decision | tried / decision |")
print("|---|---:|---:|---:|---:|---:|---:|")
for planner in (LookaheadExpert(), SearchExpert()):
    cpu = decisions = failures = tried = played = 0
    for scenario in SUITES["adversarial"]:
        env = gym.make(env_id(scenario), config={"difficulty": difficulty})
        for seed in range(500_000, 500_000 + episodes):
            env.reset(seed=seed)
            done = term = False
            while not done:
                start = time.process_time()
                action = planner.plan(env)
                cpu += time.process_time() - start
                tried += getattr(planner, "last_tried", 1)
                _, _, term, trunc, _ = env.step(action)
                decisions += 1
                done = term or trunc
            failures += bool(term)
            played += 1
    print(f"| {planner.name} | {played} | {decisions} | {failures} | {cpu / played:.2f} | {1000 * cpu / decisions:.0f} "
          f"| {tried / decisions:.2f} |")
