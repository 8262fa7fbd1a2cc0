"""The shipped checkpoints: small, loadable without unpickling, with a model card whose numbers are the
committed `focalad-rl evaluate` output."""

import json
from pathlib import Path

import pytest

from focalad_rl.checkpoint import load_checkpoint

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = {"focalad-highway": True, "sparsedrive-highway": False, "focalad-highway-ppo": True}  # → use_elai


@pytest.mark.parametrize("name, use_elai", SHIPPED.items())
def test_shipped_checkpoint_loads_and_card_matches_results(name, use_elai):
    directory = ROOT / "pretrained" / name
    assert (directory / "model.safetensors").stat().st_size < 10 * 1024 * 1024
    model, _info, _ = load_checkpoint(directory)
    assert model.config.use_elai is use_elai and not model.training
    card = (directory / "README.md").read_text()
    scored = json.loads((ROOT / "docs" / "results" / f"open_loop_{name}.json").read_text())["open_loop"]
    for split in ("nominal-val", "adversarial-val"):
        assert f"{scored[split]['planning.stp3.l2_avg']:.3f}" in card
        assert f"{100 * scored[split]['planning.stp3.collision_avg']:.3f}" in card
    assert f"focalad-rl evaluate --checkpoint pretrained/{name}" in card
