"""``focalad-rl evaluate``: score a checkpoint open loop on dataset splits (and, once built, in closed loop).

    focalad-rl evaluate --checkpoint pretrained/focalad-highway --data data/highway \
        --open-loop nominal-val adversarial-val --out runs/evaluate/focalad

Writes ``metrics.json`` ({"checkpoint", "open_loop": {split: flat metrics}}) and prints tables shaped like the
paper's (planning L2 / collision at 1/2/3 s in both conventions, motion minADE/minFDE/MR/EPA, top-k recall).
"""

from __future__ import annotations

from dataclasses import dataclass

from focalad_rl.config import ConfigError, param


@dataclass
class EvaluateConfig:
    batch_size: int = param(256, low=1, doc="open-loop batch size")
    device: str = param("auto", choices=("auto", "cpu", "cuda"), doc="auto = cuda when available")
    threads: int = param(2, low=1, high=256, doc="torch CPU threads")
    verify_data: bool = param(True, doc="check shard checksums when opening the dataset")


CONFIG = EvaluateConfig


def add_arguments(parser) -> None:
    parser.add_argument("--checkpoint", required=True, help="checkpoint directory (model.safetensors + config.json)")
    parser.add_argument("--data", default="data/highway", help="dataset root for --open-loop")
    parser.add_argument("--open-loop", nargs="*", default=[], metavar="SPLIT", help="dataset splits to score")
    parser.add_argument("--closed-loop", nargs="*", default=[], metavar="SUITE",
                        help="closed-loop suites (nominal, adversarial): built in issue 5")
    parser.add_argument("--device", choices=("auto", "cpu", "cuda"), help="override config device")


def evaluate_checkpoint(checkpoint: str, data: str, splits: list[str], config: EvaluateConfig) -> dict:
    """Open-loop metrics of ``checkpoint`` on each split: {split: flat metrics dict}."""
    from focalad_rl.checkpoint import load_checkpoint
    from focalad_rl.data.dataset import open_split
    from focalad_rl.evaluation.open_loop import evaluate_open_loop
    from focalad_rl.runtime import resolve_device, seed_everything

    seed_everything(0, config.threads)
    device = resolve_device(config.device)
    model, _, _ = load_checkpoint(checkpoint, map_location=device)
    return {split: evaluate_open_loop(model, open_split(data, split, verify=config.verify_data),
                                      config.batch_size, device) for split in splits}


def print_tables(name: str, results: dict) -> None:
    from focalad_rl.metrics import format_motion_table, format_planning_table

    for split, m in results.items():
        print(f"\n## {name} on {split} ({int(m['samples'])} samples)\n")
        for convention in ("stp3", "uniad"):
            rows = {name: {k.split(".")[-1]: v for k, v in m.items() if k.startswith(f"planning.{convention}.")}}
            print(format_planning_table(rows, convention=convention))
            print()
        print(format_motion_table({name: {k.split(".")[-1]: v for k, v in m.items() if k.startswith("motion.")}}))
        print(f"\ntop-k recall of critical agents: {m['topk_recall']:.3f} ({int(m['critical_agents'])} critical)")


def run(args, config: EvaluateConfig, run_dir) -> int:
    if args.device:
        config.device = args.device
    if args.closed_loop:
        print("focalad-rl evaluate: --closed-loop is not implemented yet (tracked in issue 5)")
        return 2
    if not args.open_loop:
        raise ConfigError("evaluate: give --open-loop SPLIT [SPLIT ...]")
    results = evaluate_checkpoint(args.checkpoint, args.data, args.open_loop, config)
    run_dir.write_metrics({"checkpoint": args.checkpoint, "data": args.data, "open_loop": results})
    print_tables(args.checkpoint, results)
    print(f"\nmetrics: {run_dir.metrics_path}")
    return 0
