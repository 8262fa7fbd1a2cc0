"""Checkpoints: round trip, atomic replace, and clear refusals of foreign or damaged files."""

import json
import pickle

import pytest
import torch
from conftest import TINY, Payload

from focalad_rl.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from focalad_rl.model import FocalAD
from focalad_rl.scene import empty_scene


def test_round_trip_gives_identical_outputs(tmp_path):
    torch.manual_seed(0)
    model = FocalAD(TINY).eval()
    head = torch.nn.Linear(16, 1)
    save_checkpoint(tmp_path / "ck", model, meta={"seed": 3}, extra_modules={"value_head": head})
    loaded, info, extra = load_checkpoint(tmp_path / "ck")
    scene = empty_scene((2,))
    scene["agents_valid"][:, :3] = True
    scene["agents"][:, :3, :, 0] = torch.arange(3.0).view(1, 3, 1) * 10
    with torch.no_grad():
        assert torch.equal(model(scene)["plan_traj"], loaded(scene)["plan_traj"])
    assert info["meta"]["seed"] == 3 and torch.equal(extra["value_head.weight"], head.weight)
    save_checkpoint(tmp_path / "ck", model)  # replacing an existing checkpoint leaves no temp or .prev behind
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ck"]


def test_other_architecture_is_refused_by_name(tmp_path):
    save_checkpoint(tmp_path / "ck", FocalAD(TINY))
    info = json.loads((tmp_path / "ck" / "config.json").read_text())
    info["model"]["hidden_dim"] = 32
    (tmp_path / "ck" / "config.json").write_text(json.dumps(info))
    with pytest.raises(CheckpointError, match=r"model.safetensors: .* has shape \[.*\], the architecture expects"):
        load_checkpoint(tmp_path / "ck")


def test_corrupt_and_foreign_files_get_one_clear_error(tmp_path):
    save_checkpoint(tmp_path / "ck", FocalAD(TINY))
    weights = tmp_path / "ck" / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:100])
    with pytest.raises(CheckpointError, match="unreadable safetensors"):
        load_checkpoint(tmp_path / "ck")
    (tmp_path / "ck" / "config.json").write_text('{"format": 99, "kind": "focalad"}')
    with pytest.raises(CheckpointError, match="format 99 is not supported"):
        load_checkpoint(tmp_path / "ck")
    with pytest.raises(CheckpointError, match="config not found"):
        load_checkpoint(tmp_path / "nowhere")


def test_a_pickle_payload_is_never_executed(tmp_path):
    marker = tmp_path / "pwned"
    save_checkpoint(tmp_path / "ck", FocalAD(TINY))
    (tmp_path / "ck" / "model.safetensors").write_bytes(pickle.dumps(Payload(marker)))
    with pytest.raises(CheckpointError):
        load_checkpoint(tmp_path / "ck")
    assert not marker.exists()
