"""Issue #17.3 and #17.4: strict configs and checkpoints, each bad input one line naming the culprit."""

from __future__ import annotations

import json
import pickle

import gymnasium as gym
import pytest
import torch
from conftest import TINY, Payload
from test_reliability import synthetic_dataset

import focalad_rl.envs  # noqa: F401
from focalad_rl.algos.pretrain import PretrainConfig
from focalad_rl.checkpoint import CheckpointError, load_checkpoint, load_training_state, save_checkpoint
from focalad_rl.cli import main
from focalad_rl.config import ConfigError, load_config, safe_load_unique
from focalad_rl.model import FocalAD

TINY_ARGS = ["--set", "model.hidden_dim=16", "--set", "model.heads=2", "--set", "model.encoder_layers=1",
        "--set", "optim.epochs=1", "--set", "optim.batch_size=4", "--set", "threads=1", "--set", "device=cpu",
        "--set", "progress=false"]


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def test_a_duplicated_section_is_refused_with_both_lines(tmp_path, capsys):
    path = tmp_path / "dup.yaml"
    path.write_text("optim:\n  lr: 0.01\nseed: 3\noptim:\n  epochs: 2\n")
    with pytest.raises(ConfigError, match=r"dup.yaml: duplicate key 'optim' at lines 1 and 4"):
        load_config(PretrainConfig, path)
    path.write_text("optim:\n  lr: 0.01\n  lr: 0.02\n")  # nested too
    with pytest.raises(ConfigError, match=r"duplicate key 'lr' at lines 2 and 3"):
        load_config(PretrainConfig, path)
    assert main(["pretrain", "--config", str(path), "--out", str(tmp_path / "run")]) == 2
    assert "duplicate key 'lr'" in _one_line(capsys)
    with pytest.raises(ConfigError, match="duplicate key 'a'"):
        load_config(PretrainConfig, None, ["model={a: 1, a: 2}"])


def test_merge_keys_still_override():
    assert safe_load_unique("base: &b {k: 1, j: 2}\nuse:\n  <<: *b\n  k: 3\n")["use"] == {"k": 3, "j": 2}


def test_non_utf8_yaml_is_one_line(tmp_path, capsys):
    path = tmp_path / "latin1.yaml"
    path.write_bytes("seed: 1  # réglage\n".encode("latin-1"))
    with pytest.raises(ConfigError, match=r"latin1.yaml: not UTF-8 text \(byte 0xe9 at offset 12\)"):
        load_config(PretrainConfig, path)
    assert main(["pretrain", "--config", str(path), "--out", str(tmp_path / "run")]) == 2
    assert "not UTF-8" in _one_line(capsys)


def test_finetune_env_id_lists_the_choices(tmp_path, capsys):
    code = main(["finetune", "--set", "env_id=focalad/foo-v0",
                 "--set", "device=cpu", "--out", str(tmp_path / "run")])
    err = _one_line(capsys)
    assert code == 2 and "env_id" in err and "focalad/foo-v0" in err
    assert "focalad/nominal-v0" in err and "focalad/adversarial-v0" in err


@pytest.mark.parametrize("config", [[1, 2], "difficulty=0.7", 3])
def test_env_config_must_be_a_mapping(config):
    with pytest.raises(ValueError, match="env config must be a dict") as err:
        gym.make("focalad/nominal-v0", config=config)
    assert "\n" not in str(err.value)


def test_pretrain_resume_with_another_architecture_names_the_keys(tmp_path, capsys):
    data = synthetic_dataset(tmp_path / "data", n_train=8, n_val=4)
    out = tmp_path / "run"
    assert main(["pretrain", "--set", f"data={data}", *TINY_ARGS, "--out", str(out)]) == 0
    capsys.readouterr()
    code = main(["pretrain", "--set", f"data={data}", *TINY_ARGS, "--set", "model.hidden_dim=32", "--set",
                 "model.heads=4", "--set", "optim.epochs=2", "--out", str(out), "--resume"])
    err = _one_line(capsys)
    assert code == 2
    assert "model.hidden_dim=16 (this run: 32)" in err and "model.heads=2 (this run: 4)" in err
    assert str(out / "checkpoints" / "last") in err


def test_wrong_kind_does_not_blame_format(tmp_path):
    path = save_checkpoint(tmp_path / "ckpt", FocalAD(TINY))
    info = json.loads((path / "config.json").read_text())
    (path / "config.json").write_text(json.dumps({**info, "kind": "sb3"}))
    with pytest.raises(CheckpointError) as err:
        load_checkpoint(path)
    assert "kind 'sb3' is not 'focalad'" in str(err.value) and "format" not in str(err.value)
    (path / "config.json").write_text(json.dumps({**info, "format": 7}))
    with pytest.raises(CheckpointError, match="format 7 is not supported"):
        load_checkpoint(path)


def test_hostile_training_state_gets_our_own_line(tmp_path):
    marker = tmp_path / "PWNED"
    path = save_checkpoint(tmp_path / "ckpt", FocalAD(TINY),
                           training_state={"step": 1})
    state = path / "training_state.pt"
    for hostile in (lambda: torch.save({"optimizer": Payload(marker)}, state),
                    lambda: state.write_bytes(pickle.dumps(Payload(marker)))):
        hostile()
        with pytest.raises(CheckpointError) as err:
            load_training_state(path)
        message = str(err.value)
        assert message == (f"{state}: refused: not plain tensor data (loading it would unpickle Python objects, "
                           "which can run code), so it was not loaded")
    torch.save({"step": 1}, state)
    state.write_bytes(state.read_bytes()[:100])  # damaged, not hostile: a different, still clean line
    with pytest.raises(CheckpointError) as err:
        load_training_state(path)
    assert str(err.value).startswith(f"{state}: unreadable training state")
    assert "\x1b" not in str(err.value) and "weights_only" not in str(err.value) and "\n" not in str(err.value)
    assert not marker.exists()
