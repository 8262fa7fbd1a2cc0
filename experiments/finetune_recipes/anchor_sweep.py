"""Issue #15's open-loop target against its robustness targets, one row per anchored recipe, from committed files.

    .venv/bin/python experiments/finetune_recipes/anchor_sweep.py --out experiments/finetune_recipes/results/anchor_sweep.md

Reads, per recipe and seed, the files `experiments/finetune_recipes/finetune_eval.sh`, `experiments/finetune_recipes/exploratory_anchor1.sh` and
`experiments/finetune_recipes/recipe_eval.sh` wrote under experiments/finetune_recipes/results/: nominal-val L2 of the executed plan, attack success
at B = 8, adversarial and merge failure at difficulty 1.0 and 0.5, failure on the held-out mined set, and
explained variance over the last 5 batches. Writes one markdown table (s0 / s1 / s2 per cell).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

FINETUNE = Path("experiments/finetune_recipes/results")
PRETRAINED_OPEN_LOOP = Path("docs/results/open_loop_focalad-highway.json")
PRETRAINED_ASR = Path("experiments/shipped_results/results/mined/focalad-highway_b8.json")
#: label, what its anchor does, file prefix of its closed-loop / mined / open-loop files, its row label there
RECIPES = (
    ("pool", "KL, weight 0.5, the mean shift at the exploration σ (≈ 1 m/s²)", "", "pool"),
    ("a1", "KL, weight 1.0 (exploratory)", "exploratory_anchor1_", "a1"),
    ("mid", "KL, weight 0.5, the mean shift at σ 0.6 m/s²", "mid_", "mid"),
    ("tight", "KL, weight 0.5, the mean shift at σ 0.3 m/s²", "tight_", "tight"),
    ("cutin", "as tight, and the head reads the next-lane cars' lateral drift (cut_in_features)", "cutin_", "cutin"),
    ("mix", "as cutin, trained at difficulties 0.5 and 1.0 (half the envs each)", "mix_", "mix"),
    ("reach", "as cutin, and the head reads where the lanes beside the ego end: a ramp (reach_features)", "reach_",
     "reach"),
    ("poolreads", "as pool (exploration σ); the head reads cut-ins and lane reach as reach does", "poolreads_",
     "poolreads"),
    ("poolmask", "as pool, retrained with the ramp mask (session 8)", "poolmask_", "poolmask"),
    ("readsafe", "poolreads' weights, with the lane-safety mask (experiments/finetune_recipes/with_lane_safety.py)", "readsafe_",
     "readsafe"),
    ("poolsafe", "pool's weights, with the lane-safety mask (experiments/finetune_recipes/with_lane_safety.py)", "poolsafe_", "poolsafe"),
    ("safe", "poolreads trained with the lane-safety mask in the loop (ppo.lane_safety)", "safe_", "safe"),
    ("safe9", "safe (configs/finetune_safe.yaml) trained again in session 9; s0 is the shipped checkpoint", "safe9_",
     "safe9"),
)
ADVERSARIAL = ("cut-in", "merge", "sudden-brake", "blind-spot", "tailgate")


def load(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.exists() else None


def failure(evaluation: dict | None, policy: str, scenarios=ADVERSARIAL) -> float | None:
    if evaluation is None or policy not in evaluation["closed_loop"]["policies"]:
        return None
    records = [r for r in evaluation["closed_loop"]["policies"][policy]["records"] if r["scenario"] in scenarios]
    return 100.0 * sum(r["failure"] for r in records) / len(records)


def closed_loop_file(prefix: str, kind: str) -> Path:
    """kind: d1.0, d0.5 or mined; the pool rows live in finetune_eval.sh's files."""
    if not prefix:
        return FINETUNE / ("mined_heldout40.json" if kind == "mined" else f"closed_loop_{kind}.json")
    if prefix == "exploratory_anchor1_":
        return FINETUNE / f"exploratory_anchor1_{kind}.json"
    return FINETUNE / (f"{prefix}mined_heldout40.json" if kind == "mined" else f"{prefix}{kind}.json")


def open_loop_file(prefix: str, label: str, seed: int) -> Path:
    if not prefix:
        return FINETUNE / f"open_loop_{label}-s{seed}.json"
    return FINETUNE / f"{prefix}open_loop-s{seed}.json"


def run_file(label: str, seed: int) -> Path:
    return FINETUNE / (f"run_exploratory_anchor1-s{seed}.json" if label == "a1" else f"run_{label}-s{seed}.json")


def asr_file(label: str, seed: int) -> Path:
    name = f"exploratory_anchor1-s{seed}" if label == "a1" else f"{label}-s{seed}"
    return FINETUNE / "mined" / f"{name}_b8.json"


def cell(values, fmt: str) -> str:
    return " / ".join("—" if v is None else format(v, fmt) for v in values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    rows = []
    for label, anchor, prefix, row in RECIPES:
        evaluations = {kind: load(closed_loop_file(prefix, kind)) for kind in ("d1.0", "d0.5", "mined")}
        l2, asr, ev = [], [], []
        for seed in range(3):
            open_loop = load(open_loop_file(prefix, label, seed))
            l2.append(None if open_loop is None else open_loop["open_loop"]["nominal-val"]["planning.stp3.l2_avg"])
            mined = load(asr_file(label, seed))
            asr.append(None if mined is None else 100.0 * mined["asr"]["pooled"]["rate"])
            run = load(run_file(label, seed))
            ev.append(None if run is None else sum(r["explained_variance"] for r in run["history"][-5:]) / 5)
        policies = [f"{row}-s{seed}" for seed in range(3)]
        rows.append(f"| {label} | {anchor} | {cell(l2, '.4f')} | {cell(asr, '.0f')} | "
                    f"{cell([failure(evaluations['d1.0'], p) for p in policies], '.1f')} | "
                    f"{cell([failure(evaluations['d1.0'], p, ('merge',)) for p in policies], '.1f')} | "
                    f"{cell([failure(evaluations['d0.5'], p) for p in policies], '.1f')} | "
                    f"{cell([failure(evaluations['mined'], p) for p in policies], '.1f')} | {cell(ev, '.2f')} |")
    reference = load(FINETUNE / "closed_loop_d1.0.json"), load(FINETUNE / "closed_loop_d0.5.json")
    pretrained_l2 = load(PRETRAINED_OPEN_LOOP)["open_loop"]["nominal-val"]["planning.stp3.l2_avg"]
    pretrained_asr = load(PRETRAINED_ASR)["asr"]["pooled"]["rate"]
    header = ("| recipe | anchor | nominal-val L2 (m, ≤ 0.1652) | attack success B = 8 (%, ≤ 18) | d 1.0 adversarial "
              "failure (%) | d 1.0 merge (%) | d 0.5 adversarial failure (%) | mined held-out set (%) | EV (last 5) |\n"
              "|---|---|---:|---:|---:|---:|---:|---:|---:|")
    pretrained = (f"Pretrained (`pretrained/focalad-highway`): nominal-val L2 {pretrained_l2:.3f} m (the target is "
                  f"+5%: {1.05 * pretrained_l2:.4f} m), attack success {100 * pretrained_asr:.0f}%, d 1.0 {failure(reference[0], 'focalad-highway'):.1f}%, "
                  f"merge {failure(reference[0], 'focalad-highway', ('merge',)):.1f}%, d 0.5 "
                  f"{failure(reference[1], 'focalad-highway'):.1f}%; every cell is s0 / s1 / s2; — = not measured.")
    text = ("# The anchor's strength: open loop against robustness (issue #15)\n\n"
            "    .venv/bin/python experiments/finetune_recipes/anchor_sweep.py --out experiments/finetune_recipes/results/anchor_sweep.md\n\n"
            f"{header}\n" + "\n".join(rows) + f"\n\n{pretrained}\n")
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
