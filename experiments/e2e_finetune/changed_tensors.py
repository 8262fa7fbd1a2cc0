"""Which of FocalAD's tensors a fine-tune changed, per part, against the checkpoint it started from.

    .venv/bin/python experiments/e2e_finetune/changed_tensors.py runs/finetune/e2e-study/e2e-s0/checkpoints/last \
        [--init pretrained/focalad-highway] [--out experiments/e2e_finetune/results/changed_e2e-s0.json]

Per part (encoder, elai, planner): how many tensors differ at all, and the relative change ‖θ − θ₀‖ / ‖θ₀‖ of the
part's parameters. Reads safetensors only.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from safetensors.torch import load_file


def changed(checkpoint: Path, init: Path) -> dict:
    after, before = load_file(str(checkpoint / "model.safetensors")), load_file(str(init / "model.safetensors"))
    missing = [k for k in before if k not in after and not k.startswith(("refinement.", "value_head."))]
    if missing:
        raise SystemExit(f"{checkpoint}: has no tensor {missing[0]!r} of --init {init}: another architecture "
                         "(the no-ELAI twin starts from pretrained/sparsedrive-highway)")
    parts: dict[str, dict] = {}
    for key, value in before.items():
        part = key.split(".", 1)[0]
        if part in ("refinement", "value_head"):
            continue
        entry = parts.setdefault(part, {"tensors": 0, "changed": 0, "delta_sq": 0.0, "norm_sq": 0.0})
        entry["tensors"] += 1
        new = after[key].to(torch.float64)
        old = value.to(torch.float64)
        entry["changed"] += int(not torch.equal(new, old))
        entry["delta_sq"] += float((new - old).square().sum())
        entry["norm_sq"] += float(old.square().sum())
    return {part: {"tensors": e["tensors"], "changed": e["changed"],
                   "relative_change": (e["delta_sq"] ** 0.5) / max(e["norm_sq"] ** 0.5, 1e-12)}
            for part, e in parts.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("--init", type=Path, default=Path("pretrained/focalad-highway"))
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    result = {"checkpoint": str(args.checkpoint), "init": str(args.init), "parts": changed(args.checkpoint, args.init)}
    text = json.dumps(result, indent=1)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
