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


def _leader_script():
    import importlib.util

    spec = importlib.util.spec_from_file_location("leader_sensitivity", ROOT / "experiments" / "leader_sensitivity" / "leader_sensitivity.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_shipped_planner_brakes_for_its_leader_and_elai_selects_it():
    """Issue #13's guard: a leader closing at 5 m/s moved from 40 m to 10 m ahead shortens the shipped plan's 3 s
    point by at least half of what the expert's labels do (experiments/leader_sensitivity/), and ELAI's
    top-k holds that leader."""
    import gymnasium as gym
    import torch

    import focalad_rl.envs  # noqa: F401
    from focalad_rl.scene import scene_from_observation

    script = _leader_script()
    measured = ROOT / "experiments" / "leader_sensitivity" / "leader_sensitivity.jsonl"
    lines = [json.loads(x) for x in measured.read_text().splitlines()]
    expert = next(x for x in lines if x["checkpoint"] == "pretrained/focalad-highway" and "revision" not in x)
    model, _, _ = load_checkpoint(ROOT / "pretrained" / "focalad-highway")
    scenes = []
    for seed, speed in ((0, 20.0), (1, 25.0), (2, 30.0)):
        env = gym.make("focalad/nominal-v0", config={"traffic_count": 0, "ego_speed": speed})
        obs, _ = env.reset(seed=seed)
        scenes.append(scene_from_observation(obs))
    batch = torch.stack(scenes)
    near, far = script.place_leader(batch, script.NEAR), script.place_leader(batch, script.FAR)
    shortening = script.plan_end(model, far) - script.plan_end(model, near)
    assert torch.all(shortening >= 0.5 * expert["expert_shortening_m"]), shortening.tolist()
    with torch.no_grad():
        picked = model(near)["topk_index"]
    assert torch.all((picked == 0).any(-1)), "the placed leader (slot 0) is in ELAI's top-k"
