"""Trace one closed-loop episode decision by decision: ego speed and measured acceleration, the lead vehicle, and
what the policy planned. The diagnosis tool behind experiments/superseded-2026-12-15/copycat.md.

    .venv/bin/python experiments/superseded-2026-12-15/closed_loop_trace.py --policy pretrained/focalad-highway --scenario nominal --seed 500000
    .venv/bin/python experiments/superseded-2026-12-15/closed_loop_trace.py --policy expert --scenario nominal --seed 500000

``--policy`` is anything ``focalad-rl evaluate`` accepts (a checkpoint directory, ``expert``,
``constant-velocity``). The lead is the nearest agent ahead whose centre is within 2 m of the ego's lane axis
(ego frame). ``plan_x3s`` is how far the plan goes in 3 s (m) and ``plan_v_end`` its speed over the last 0.5 s
(m/s): a planner that reacts to a slower lead plans less than ``3 * speed``. ``--probe-at T`` replans the
decision at T s with the lead moved (its whole history shifted along x) to 5, 10, 20 and 40 m ahead.
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def lead_vehicle(obs: dict) -> tuple[float, float]:
    """(gap along x to the nearest in-lane agent ahead (m, centre to centre), its vx (m/s)); NaN when none."""
    agents, valid = obs["agents"][:, -1], obs["agents_valid"][:, -1]
    ahead = [(float(a[0]), float(a[4])) for a, ok in zip(agents, valid) if ok and abs(a[1]) < 2.0 and a[0] > 0]
    return min(ahead) if ahead else (float("nan"), float("nan"))


def probe(policy, obs: dict, gap: float) -> float:
    """plan_x3s (m) for ``obs`` with the lead's whole history shifted so that it is ``gap`` m ahead now."""
    agents, valid = obs["agents"][:, -1], obs["agents_valid"][:, -1]
    lead = min((i for i in range(len(agents)) if valid[i] and abs(agents[i, 1]) < 2.0 and agents[i, 0] > 0),
               key=lambda i: agents[i, 0])
    moved = {key: value.copy() for key, value in obs.items()}
    moved["agents"][lead, :, 0] += gap - agents[lead, 0]
    return round(float(policy.act(moved).reshape(6, 2)[5, 0]), 3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", required=True)
    parser.add_argument("--scenario", default="nominal")
    parser.add_argument("--seed", type=int, default=500000)
    parser.add_argument("--difficulty", type=float, default=0.5)
    parser.add_argument("--duration", type=float, default=15.0)
    parser.add_argument("--json", action="store_true", help="one JSON line per decision instead of a table")
    parser.add_argument("--probe-at", type=float, default=None,
                        help="at this time (s), also print plan_x3s with the lead moved to 5/10/20/40 m ahead")
    args = parser.parse_args()

    import gymnasium as gym
    import highway_env  # noqa: F401
    import torch

    import focalad_rl.envs  # noqa: F401
    from focalad_rl.evaluation.policies import policy_from_spec
    from focalad_rl.scene import env_id

    torch.set_num_threads(1)
    policy = policy_from_spec(args.policy)
    config = {"duration": args.duration, "difficulty": args.difficulty, **policy.env_config}
    env = gym.make(env_id(args.scenario), config=config)
    obs, _ = env.reset(seed=args.seed)
    if not args.json:
        print("    t  speed  accel  lead_gap  lead_vx  plan_x3s  plan_v_end")
    for step in range(int(args.duration / 0.5) + 1):
        action = policy.act(obs)
        gap, lead_vx = lead_vehicle(obs)
        if args.probe_at is not None and abs(step * 0.5 - args.probe_at) < 1e-9 and np.isfinite(gap):
            print(json.dumps({"probe_t": args.probe_at, "lead_gap": gap, "plan_x3s_with_lead_at":
                              {str(d): probe(policy, obs, d) for d in (5.0, 10.0, 20.0, 40.0)}}))
        row = {"t": step * 0.5, "speed": float(obs["ego_status"][0]), "accel": float(obs["ego_status"][1]),
               "lead_gap": gap, "lead_vx": lead_vx}
        if isinstance(action, np.ndarray) and action.shape == (12,) and policy.name != "expert":
            plan = action.reshape(6, 2)
            row.update(plan_x3s=float(plan[5, 0]), plan_v_end=float((plan[5, 0] - plan[4, 0]) / 0.5))
        obs, _, terminated, truncated, info = env.step(action)
        if args.json:
            print(json.dumps(row))
        else:
            print(f"{row['t']:5.1f} {row['speed']:6.2f} {row['accel']:+6.2f} {gap:9.1f} {lead_vx:8.2f} "
                  f"{row.get('plan_x3s', float('nan')):9.2f} {row.get('plan_v_end', float('nan')):11.2f}")
        if terminated or truncated:
            print(json.dumps({"end_t": row["t"] + 0.5, "crashed": bool(info["crashed"])}))
            break


if __name__ == "__main__":
    main()
