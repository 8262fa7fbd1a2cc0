"""DAgger end to end on a tiny budget: the planner drives, the lookahead expert labels, training resumes."""

import json

import numpy as np
import pytest

from focalad_rl.cli import main
from focalad_rl.data.dataset import open_split

TINY = ["--set", "model.hidden_dim=16", "--set", "model.heads=2", "--set", "model.encoder_layers=1"]


@pytest.fixture(scope="module")
def start(tmp_path_factory):
    """A tiny dataset and a 1-epoch planner trained on it."""
    root = tmp_path_factory.mktemp("dagger")
    data = root / "data"
    assert main(["collect", "--out", str(data), "--set", "nominal_train.episodes=2", "--set",
                 "nominal_val.episodes=1", "--set", "adversarial_val.episodes=1", "--set", "workers=1",
                 "--set", "episode_duration=8.0", "--set", "progress=false"]) == 0
    run = root / "pre"
    assert main(["pretrain", "--out", str(run), "--set", f"data={data}", "--set", "optim.epochs=1",
                 "--set", "progress=false", "--set", "val_splits=[nominal-val]", *TINY]) == 0
    return data, run / "checkpoints" / "last"


def dagger_args(data, init, out, rounds):
    return ["dagger", "--out", str(out), "--set", f"init={init}", "--set", f"rounds={rounds}",
            "--set", "episodes_per_round=2", "--set", "episode_duration=8.0", "--set", "workers=1",
            "--set", f"pretrain.data={data}", "--set", "pretrain.optim.epochs=1", "--set", "pretrain.progress=false",
            "--set", "pretrain.val_splits=[nominal-val]", *[a.replace("model.", "pretrain.model.") for a in TINY]]


def test_rounds_relabel_with_the_expert_and_resume(start, tmp_path, capsys):
    data, init = start
    out = tmp_path / "dagger"
    assert main(dagger_args(data, init, out, rounds=1)) == 0
    split = open_split(out / "data", "dagger-r0")
    assert len(split) > 0
    batch = split[np.arange(len(split))]
    meta = json.loads((out / "data" / "manifest.json").read_text())["splits"]["dagger-r0"]
    assert meta["labeller"] == "lookahead-expert" and meta["num_samples"] == len(split)
    # the label is the expert's path, not what the (barely trained) planner did: both move forward
    future = batch["ego_future"]
    assert (future[:, -1, 0] > future[:, 0, 0]).all()
    assert (out / "checkpoints" / "last" / "config.json").is_file()
    trained = json.loads((out / "rounds" / "r0" / "metrics.json").read_text())
    assert trained["dagger"]["samples"] == len(split)
    # a second call with two rounds keeps round 0 and runs round 1 from round 0's weights
    assert main(dagger_args(data, init, out, rounds=2)) == 0
    assert "round 1/2 already done" in capsys.readouterr().err
    r1 = json.loads((out / "rounds" / "r1" / "metrics.json").read_text())["dagger"]
    assert r1["driver"].endswith("r0/checkpoints/last")
    assert len(open_split(out / "data", "dagger-r1")) > 0


def test_dagger_needs_a_starting_checkpoint(start, tmp_path, capsys):
    data, _ = start
    assert main(["dagger", "--out", str(tmp_path / "x"), "--set", f"pretrain.data={data}"]) == 2
    assert "set init=CHECKPOINT" in capsys.readouterr().err
