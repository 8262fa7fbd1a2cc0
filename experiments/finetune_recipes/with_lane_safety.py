"""A copy of a fine-tuned checkpoint whose head also masks unsafe lane changes (``lane_safety``, refinement.safe_lanes).

    .venv/bin/python experiments/finetune_recipes/with_lane_safety.py runs/finetune/issue15/N-s0/checkpoints/last \
        runs/finetune/issue15/Q-s0/checkpoints/last

The weights are the same; only the head's spec in config.json gains ``lane_safety: true``, so evaluating the copy
shows what the rule alone changes. The copy's ``meta.lane_safety_from`` names the source. A head without lane
changes is refused. The run's metrics.json is copied beside ``checkpoints/`` so the recipe scripts find it.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path, help="a fine-tuned checkpoint directory (config.json + model.safetensors)")
    parser.add_argument("target", type=Path)
    args = parser.parse_args()
    config = json.loads((args.source / "config.json").read_text())
    meta = config.get("meta", {})
    key = "head" if "head" in meta else "refinement"  # meta.head (HeadSpec), or an older checkpoint's spec
    spec = meta.get(key)
    if not isinstance(spec, dict) or not spec.get("lane_change"):
        raise SystemExit(f"{args.source}/config.json: meta.{key} has no lane_change head to mask")
    config["meta"][key] = spec | {"lane_safety": True}
    config["meta"]["lane_safety_from"] = str(args.source)
    args.target.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(args.source / "model.safetensors", args.target / "model.safetensors")
    (args.target / "config.json").write_text(json.dumps(config, indent=1) + "\n")
    run_metrics = args.source.parent.parent / "metrics.json"
    if run_metrics.is_file():
        shutil.copyfile(run_metrics, args.target.parent.parent / "metrics.json")
    print(f"{args.target}: {args.source} with lane_safety")


if __name__ == "__main__":
    main()
