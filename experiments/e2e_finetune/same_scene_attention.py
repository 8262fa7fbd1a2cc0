"""Did fine-tuning change where ELAI looks? Both networks on the very same scenes.

While the fine-tuned checkpoint drives the closed-loop protocol, the pretrained network is run on each observation
it meets; at every decision both ELAIs' α mass on the scenario's adversary (and, during a lane change, on the car
behind in the target lane) is recorded, so the difference is ELAI's, not the scenes'. Paired per decision; the
interval is a bootstrap over episodes.

    .venv/bin/python experiments/e2e_finetune/same_scene_attention.py runs/finetune/e2e-study/named/e2e-s0 \
        --episodes 20 --difficulty 1.0 --out experiments/e2e_finetune/results/same_scene_attention_e2e-s0.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from focalad_rl import scene as S
from focalad_rl.evaluation.attention import DEFAULT_RANGE_M, TARGETS, decision_record, decision_targets
from focalad_rl.evaluation.closed_loop import SUITES, EpisodeJob, held_out_seeds, play_episode
from focalad_rl.evaluation.policies import FocalADPolicy


def bootstrap_mean(values: np.ndarray, groups: np.ndarray, draws: int = 2000, seed: int = 0) -> list[float]:
    """95% interval of the mean of ``values``, resampling whole groups (episodes)."""
    rng = np.random.default_rng(seed)
    keys = np.unique(groups)
    by_group = [values[groups == k] for k in keys]
    means = [np.concatenate([by_group[i] for i in rng.integers(len(keys), size=len(keys))]).mean()
             for _ in range(draws)]
    return [float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("--reference", default="pretrained/focalad-highway")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--difficulty", type=float, default=1.0)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    tuned, reference = FocalADPolicy(args.checkpoint), FocalADPolicy(args.reference)
    rows = []
    for scenario in SUITES["adversarial"]:
        for i, seed in enumerate(held_out_seeds(args.episodes)):
            def observe(obs, info, action, env, scenario=scenario, seed=seed):
                targets = decision_targets(obs, info, action, env, DEFAULT_RANGE_M)
                with torch.no_grad():
                    theirs = reference.model(S.scene_from_observation(obs).unsqueeze(0))
                rows.append({"scenario": scenario, "seed": seed,
                             "tuned": decision_record(targets, tuned.last_output, True),
                             "reference": decision_record(targets, theirs, True)})

            play_episode(tuned, EpisodeJob(0, scenario, seed, i, args.difficulty, 15.0), on_decision=observe)
    result = {"checkpoint": args.checkpoint, "reference": args.reference, "episodes_per_scenario": args.episodes,
              "difficulty": args.difficulty, "range_m": DEFAULT_RANGE_M, "summary": {}}
    for target in TARGETS:
        for scenario in [*SUITES["adversarial"], "pooled"]:
            picked = [r for r in rows if r["tuned"][f"{target}_slot"] != -1
                      and (scenario == "pooled" or r["scenario"] == scenario)]
            if not picked:
                continue
            tuned_share = np.array([r["tuned"][f"{target}_alpha"] for r in picked])
            ref_share = np.array([r["reference"][f"{target}_alpha"] for r in picked])
            groups = np.array([hash((r["scenario"], r["seed"])) for r in picked])
            result["summary"][f"{target}/{scenario}"] = {
                "decisions": len(picked), "tuned_share": float(tuned_share.mean()),
                "reference_share": float(ref_share.mean()), "difference": float((tuned_share - ref_share).mean()),
                "difference_ci": bootstrap_mean(tuned_share - ref_share, groups),
                "tuned_recall": float(np.mean([r["tuned"][f"{target}_in_topk"] for r in picked])),
                "reference_recall": float(np.mean([r["reference"][f"{target}_in_topk"] for r in picked]))}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    for key, row in result["summary"].items():
        print(f"{key:22s} n={row['decisions']:5d} tuned {100 * row['tuned_share']:5.1f}%  pretrained "
              f"{100 * row['reference_share']:5.1f}%  diff {100 * row['difference']:+5.1f} pp "
              f"[{100 * row['difference_ci'][0]:+.1f}, {100 * row['difference_ci'][1]:+.1f}]  recall "
              f"{100 * row['tuned_recall']:.1f} / {100 * row['reference_recall']:.1f}")


if __name__ == "__main__":
    main()
