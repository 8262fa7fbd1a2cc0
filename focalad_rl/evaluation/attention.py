"""Where ELAI looks in closed loop: α mass and top-k recall of the threats, decision by decision.

A FocalAD checkpoint plays the closed-loop protocol (:mod:`focalad_rl.evaluation.closed_loop`: episode i of a
scenario uses seed ``seed_base + i``, at ``difficulty``, for ``duration`` s) acting exactly as in evaluation
(:class:`~focalad_rl.evaluation.policies.FocalADPolicy`: argmax mode, plus the fine-tuned head when the checkpoint
has one). At every decision the network's own output for that scene (``policy.last_output``) is read and two
targets are looked up among the scene's agent slots (``info["agent_ids"]``: the simulator id of the vehicle in
each slot, -1 for an empty one):

* the adversary: the scenario's principal scripted vehicle (``env.ground_truth.adversary_id``; the helpers a
  scenario places beside it, e.g. tailgate's braking lead, are not it);
* the car behind in the target lane: while a lane change is in progress, i.e. the lane the decision's plan ends
  in (:func:`plan_target_lane`, the rule ``EgoVehicle.set_plan`` announces) is a main-road lane other than the
  ego's current one, the nearest vehicle behind the ego in that lane (``road.neighbour_vehicles``, the
  follower MOBIL reads).

A target is measured at a decision when it is in the scene (in a slot, present in the current frame: what ELAI
can pick) within ``range_m`` m (centre distance); the decision then counts its α mass and whether it is in the
valid top-k (:func:`focalad_rl.metrics.attention.slot_attention`). A checkpoint without ELAI (``use_elai:
false``, e.g. the SparseDrive-style baseline) outputs α ≡ 0 and no valid top-k: its shares and recalls are
reported as ``None`` ("no ELAI"), not as zeros, while the decision counts are still given.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Sequence
from typing import Any

import numpy as np

from focalad_rl import scene as S
from focalad_rl.envs.config import check_env_section
from focalad_rl.evaluation.closed_loop import (
    HELD_OUT_SEED_BASE,
    OWN_ENV_KEYS,
    EpisodeJob,
    held_out_seeds,
    play_episode,
    suite_scenarios,
)
from focalad_rl.evaluation.policies import FocalADPolicy
from focalad_rl.metrics.attention import attention_summary, slot_attention

DEFAULT_RANGE_M = 40.0
TARGETS = ("adversary", "rear")  # the scenario's adversary; the car behind in the target lane
NO_SLOT = -1


def slot_of(agent_ids: np.ndarray, vehicle_id: int) -> int:
    """The agent slot holding simulator vehicle ``vehicle_id`` ([N] int ids per slot, -1 empty), or -1."""
    if vehicle_id < 0:
        return NO_SLOT
    hits = np.flatnonzero(np.asarray(agent_ids) == vehicle_id)
    return int(hits[0]) if hits.size else NO_SLOT


def plan_target_lane(base, action: np.ndarray):
    """The main-road lane index the plan ``action`` ([12] ego-frame waypoints, m) ends in, or None.

    The lane closest to the last waypoint, as ``EgoVehicle.set_plan`` announces it; a plan ending off the main
    lanes (the on-ramp) is None. ``base`` is the unwrapped env at the decision (before the action is applied).
    """
    ego = base.vehicle
    end = S.ego_to_world(np.asarray(action, dtype=np.float64).reshape(-1, 2), ego.position, ego.heading)[-1]
    lane = base.road.network.get_closest_lane_index(end, ego.heading)
    main_lanes = getattr(ego, "main_lanes", None)
    return lane if main_lanes is None or lane in main_lanes else None


def decision_targets(obs: dict[str, np.ndarray], info: dict, action: np.ndarray, env, range_m: float
                     ) -> dict[str, Any]:
    """The slots of the two targets at one decision (before ``action`` is applied).

    Returns ``{"adversary_slot", "adversary_distance_m", "lane_change", "rear_id", "rear_slot",
    "rear_distance_m"}``: a slot is -1 (distance None) when the target is not in the scene, not present in the
    current frame or farther than ``range_m``; ``rear_id`` is the simulator id of the car behind in the target
    lane (-1 when there is no lane change or no such car on the road, in the scene or not).
    """
    base = env.unwrapped
    ids = info["agent_ids"]
    present = np.asarray(obs["agents_valid"])[:, -1].astype(bool)

    def locate(vehicle_id: int) -> tuple[int, float | None]:
        slot = slot_of(ids, vehicle_id)
        if slot == NO_SLOT or not present[slot]:
            return NO_SLOT, None
        distance = float(np.hypot(*np.asarray(obs["agents"])[slot, -1, 0:2]))  # ego at the origin
        return (slot, distance) if distance <= range_m else (NO_SLOT, None)

    adversary_slot, adversary_distance = locate(int(base.ground_truth.adversary_id))
    target = plan_target_lane(base, action)
    lane_change = target is not None and target != base.vehicle.lane_index
    rear = base.road.neighbour_vehicles(base.vehicle, target)[1] if lane_change else None
    rear_id = int(rear.agent_id) if rear is not None else NO_SLOT
    rear_slot, rear_distance = locate(rear_id)
    return {"adversary_slot": adversary_slot, "adversary_distance_m": adversary_distance,
            "lane_change": bool(lane_change), "rear_id": rear_id, "rear_slot": rear_slot,
            "rear_distance_m": rear_distance}


def decision_record(targets: dict[str, Any], output, elai: bool) -> dict[str, Any]:
    """``targets`` (:func:`decision_targets`) plus, per target in a slot, its α mass and top-k membership
    (``<target>_alpha``, ``<target>_in_topk``; None without ELAI or without a slot) and ``topk_size`` (valid picks).

    ``output``: the network's output TensorDict for the decision's scene (batch [1]).
    """
    index, valid, alpha = (output[key][0].cpu().numpy() for key in ("topk_index", "topk_valid", "alpha"))
    record = {**targets, "topk_size": int(valid.sum())}
    for target in TARGETS:
        slot = targets[f"{target}_slot"]
        share, hit = slot_attention(index, valid, alpha, slot) if elai and slot != NO_SLOT else (None, None)
        record[f"{target}_alpha"], record[f"{target}_in_topk"] = share, hit
    return record


def summarise(decisions: Sequence[dict[str, Any]], elai: bool) -> dict[str, Any]:
    """Per target, :func:`~focalad_rl.metrics.attention.attention_summary` over the decisions that measure it
    (its shares and recall None without ELAI), and the decision counts:
    ``{"decisions", "adversary": {...}, "rear": {...}, "lane_change_decisions", "rear_on_road", "rear_in_scene"}``
    (``rear_on_road``: lane-change decisions with a car behind in the target lane; ``rear_in_scene``: of those,
    with that car in the scene within range, the ones ``rear`` is measured on)."""
    out: dict[str, Any] = {"decisions": len(decisions)}
    for target in TARGETS:
        rows = [d for d in decisions if d[f"{target}_slot"] != NO_SLOT]
        episodes = [(d["scenario"], d["seed"]) for d in rows]
        if elai:
            summary = attention_summary([d[f"{target}_alpha"] for d in rows], [d[f"{target}_in_topk"] for d in rows],
                                        [1.0 / max(d["topk_size"], 1) for d in rows], episodes)
        else:  # no ELAI: nothing to share out; the counts still say how often the target was there
            summary = {**attention_summary([], [], [], []), "decisions": len(rows),
                       "episodes": len(set(episodes))}
        out[target] = summary
    changing = [d for d in decisions if d["lane_change"]]
    out["lane_change_decisions"] = len(changing)
    out["rear_on_road"] = sum(d["rear_id"] != NO_SLOT for d in changing)
    out["rear_in_scene"] = sum(d["rear_slot"] != NO_SLOT for d in changing)
    return out


def measure_attention(policy: FocalADPolicy, suites: Sequence[str] = ("adversarial",),
                      episodes_per_scenario: int = 20, seed_base: int = HELD_OUT_SEED_BASE, difficulty: float = 0.5,
                      duration: float = 15.0, range_m: float = DEFAULT_RANGE_M, workers: int = 1,
                      env: dict[str, Any] | None = None) -> dict[str, Any]:
    """Play the protocol's episodes with ``policy`` and measure where its ELAI looks (module docstring).

    Returns (JSON-able): ``{"policy", "checkpoint", "elai", "top_k", "protocol": {suites, scenarios,
    episodes_per_scenario, seed_base, difficulty, duration, range_m[, env]}, "summary": {scenario: summarise(…),
    "pooled": summarise(all decisions)}, "episodes": [{scenario, seed, failure, steps}], "decisions": [record with
    scenario, seed, step]}``.
    """
    if range_m <= 0:
        raise ValueError(f"range_m must be positive, got {range_m}")
    env = dict(env or {})
    check_env_section(env, OWN_ENV_KEYS, "attention")
    scenarios = suite_scenarios(suites)
    seeds = held_out_seeds(episodes_per_scenario, seed_base)
    jobs = [EpisodeJob(0, scenario, seed, i, float(difficulty), float(duration), env=env)
            for scenario in scenarios for i, seed in enumerate(seeds)]
    if workers <= 1:
        _init_worker(policy, range_m)
        played = [_play(job) for job in jobs]
    else:
        chunk = max(1, len(jobs) // (4 * workers))
        with mp.get_context("spawn").Pool(workers, initializer=_init_worker, initargs=(policy, range_m)) as pool:
            played = pool.map(_play, jobs, chunksize=chunk)
    config = policy.model.config
    elai = bool(config.use_elai)
    decisions = [d for _, rows in played for d in rows]
    summary = {s: summarise([d for d in decisions if d["scenario"] == s], elai) for s in scenarios}
    summary["pooled"] = summarise(decisions, elai)
    protocol = {"suites": list(suites), "scenarios": scenarios, "episodes_per_scenario": int(episodes_per_scenario),
                "seed_base": int(seed_base), "difficulty": float(difficulty), "duration": float(duration),
                "range_m": float(range_m), **({"env": env} if env else {})}
    return {"policy": policy.name, "checkpoint": policy.checkpoint, "elai": elai, "top_k": int(config.top_k),
            "protocol": protocol, "summary": summary, "episodes": [episode for episode, _ in played],
            "decisions": decisions}


_STATE: dict[str, Any] = {}  # per process: the policy and the range, set once by the pool initializer


def _init_worker(policy: FocalADPolicy, range_m: float) -> None:
    _STATE.update(policy=policy, range_m=range_m)


def _play(job: EpisodeJob) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """One episode: ({scenario, seed, failure, steps}, its decision records)."""
    policy, range_m = _STATE["policy"], _STATE["range_m"]
    elai = bool(policy.model.config.use_elai)
    rows: list[dict[str, Any]] = []

    def observe(obs, info, action, env) -> None:
        record = decision_record(decision_targets(obs, info, action, env, range_m), policy.last_output, elai)
        rows.append({"scenario": job.scenario, "seed": job.seed, "step": len(rows), **record})

    episode = play_episode(policy, job, on_decision=observe)
    return {"scenario": job.scenario, "seed": job.seed, "failure": bool(episode.failure),
            "steps": len(rows)}, rows
