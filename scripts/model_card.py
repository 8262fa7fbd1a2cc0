"""Write a pretrained checkpoint's model card from committed result files (no number is typed by hand).

    .venv/bin/python scripts/model_card.py pretrained/focalad-highway \
        --title "FocalAD (ELAI + FLA), highway" --train docs/results/pretrain_focalad-highway.json \
        --eval docs/results/open_loop_focalad-highway.json --train-command "..." --data-command "..."
"""

from __future__ import annotations

import argparse
from pathlib import Path

from focalad_rl.runs import read_json

ROWS = (("planning.stp3.l2_1s", "L2 1 s (m)", 1), ("planning.stp3.l2_2s", "L2 2 s (m)", 1),
        ("planning.stp3.l2_3s", "L2 3 s (m)", 1), ("planning.stp3.l2_avg", "L2 avg (m)", 1),
        ("planning.stp3.collision_avg", "collision avg (%)", 100),
        ("planning.uniad.l2_avg", "L2 avg, UniAD convention (m)", 1),
        ("planning.uniad.collision_avg", "collision avg, UniAD convention (%)", 100),
        ("motion.min_ade", "minADE (m)", 1), ("motion.min_fde", "minFDE (m)", 1), ("motion.miss_rate", "MR", 1),
        ("motion.epa", "EPA", 1), ("topk_recall", "top-k recall of critical agents", 1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("--title", required=True)
    parser.add_argument("--train", type=Path, required=True, help="the training run's metrics.json (copied)")
    parser.add_argument("--eval", type=Path, required=True, help="`focalad-rl evaluate` metrics.json (copied)")
    parser.add_argument("--train-command", required=True)
    parser.add_argument("--data-command", required=True)
    parser.add_argument("--notes", default="")
    parser.add_argument("--data-dir", default="data/highway", help="the dataset the open-loop numbers were scored on")
    parser.add_argument("--closed-loop", type=Path, action="append", default=[],
                        help="`focalad-rl evaluate --closed-loop` metrics.json to tabulate (repeatable)")
    args = parser.parse_args()
    train = read_json(args.train)
    if "seed" not in train and "config" in train:  # a fine-tuning run: make it look like a training summary
        ppo = train["config"]["ppo"]
        train = {**train, "seed": ppo["seed"], "epochs": train["iterations"], "steps": train["frames"],
                 "train_samples": train["frames"], "samples_per_s": train["frames_per_s"]}
    scored = read_json(args.eval)["open_loop"]
    size = (args.checkpoint / "model.safetensors").stat().st_size
    splits = list(scored)
    lines = [f"# {args.title}", "",
             (f"Weights: `model.safetensors` ({size / 1e6:.2f} MB, safetensors; loading never unpickles). "
             "Architecture: `config.json` (`model` = `focalad_rl.model.ModelConfig`)."), "",
             "## How it was made", "",
             (f"- data: `{args.data_command}` (deterministic from the seeds in the manifest: nominal-train seeds "
             "0.., nominal-val 100000.., adversarial-val 200000.., expert-survived episodes only)"),
             f"- training: `{args.train_command}`",
             (f"- seed {train['seed']}, {train['epochs']} epochs, {train['steps']} steps, "
             f"{train['train_samples']} train samples, wall time {train['wall_s']:.0f} s on the shared 2-core CPU "
             f"({train['samples_per_s']:.0f} samples/s)"),
             "", "## Open-loop metrics", "",
             (f"Reproduce: `focalad-rl evaluate --checkpoint {args.checkpoint} --data {args.data_dir} --open-loop "
             f"{' '.join(splits)}`. Raw output: `{args.eval}`."), "",
             "| metric | " + " | ".join(splits) + " |", "|---|" + "---:|" * len(splits)]
    for key, label, scale in ROWS:
        lines.append(f"| {label} | " + " | ".join(f"{scale * scored[s][key]:.3f}" for s in splits) + " |")
    lines += ["", "Samples: " + ", ".join(f"{s} {int(scored[s]['samples'])}" for s in splits) + ". One training "
              "seed: see `experiments/ablation/ablation.md` for the spread over seeds.", ""]
    for path in args.closed_loop:
        block = read_json(path)["closed_loop"]
        proto = block["protocol"]
        scenarios = sorted(next(iter(block["policies"].values()))["table"]["scenarios"])
        lines += [f"## Closed-loop failure rate (%), difficulty {proto['difficulty']}", "",
                  (f"{proto['episodes_per_scenario']} held-out episodes per scenario ({_block(proto)}seeds "
                   f"{proto['seed_base']}+, difficulty {proto['difficulty']}, {proto['duration']} s), 95% Wilson "
                   "intervals. Failure = any "
                   "ending but the time limit (collision, off-road, other); the last column gives collisions / "
                   f"off-road endings over all episodes. Raw: `{path}`."),
                  "", "| policy | " + " | ".join(scenarios) + " | adversarial pooled | collisions / off-road |",
                  "|---|" + "---:|" * (len(scenarios) + 2)]
        for name, policy in block["policies"].items():
            table = policy["table"]
            cells = [_rate(table["scenarios"][scenario]["failure"]) for scenario in scenarios]
            cells.append(_rate(table["adversarial"]["failure"]))
            cells.append(f"{table['all']['collision']['events']} / {table['all']['off_road']['events']}")
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
    if args.notes:
        lines += ["## Notes", "", args.notes, ""]
    (args.checkpoint / "README.md").write_text("\n".join(lines))
    print(args.checkpoint / "README.md")


def _block(protocol: dict) -> str:
    """The protocol block's words: the test block is played once per checkpoint and logged."""
    block = protocol.get("block")
    if block == "test":
        return "the test block, played once and logged in docs/results/test_log.jsonl; "
    return f"the {block} block; " if block else ""


def _rate(r: dict) -> str:
    return f"{100 * r['rate']:.0f} [{100 * r['ci'][0]:.0f}, {100 * r['ci'][1]:.0f}]"


if __name__ == "__main__":
    main()
