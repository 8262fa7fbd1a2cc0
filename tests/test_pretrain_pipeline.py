"""A tiny collect → pretrain → evaluate run end to end, plus resume."""

import json

import pytest

from focalad_rl.cli import main

TINY_MODEL = ["--set", "model.hidden_dim=16", "--set", "model.heads=2", "--set", "model.encoder_layers=1"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("pipeline") / "data"
    code = main(["collect", "--out", str(root), "--set", "nominal_train.episodes=3", "--set",
                 "nominal_val.episodes=1", "--set", "adversarial_val.episodes=2", "--set", "workers=1",
                 "--set", "episode_duration=8.0", "--set", "progress=false"])
    assert code == 0
    return root


def test_collect_pretrain_evaluate(dataset, tmp_path, capsys):
    run = tmp_path / "pre"
    assert main(["pretrain", "--out", str(run), "--set", f"data={dataset}", "--set", "optim.epochs=2",
                 "--set", "progress=false", *TINY_MODEL]) == 0
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["steps"] == 2 and set(metrics["val"]) == {"nominal-val", "adversarial-val"}
    first, last = (h["val"]["nominal-val"]["planning.stp3.l2_avg"] for h in (metrics["history"][0],
                                                                              metrics["history"][-1]))
    assert 0 < last < 10 and first > 0
    assert (run / "config.yaml").is_file() and (run / "checkpoints" / "last" / "model.safetensors").is_file()

    out = tmp_path / "ev"
    assert main(["evaluate", "--checkpoint", str(run / "checkpoints" / "last"), "--data", str(dataset),
                 "--open-loop", "nominal-val", "--out", str(out)]) == 0
    scored = json.loads((out / "metrics.json").read_text())["open_loop"]["nominal-val"]
    # the evaluate command reproduces the training run's own final validation numbers
    assert scored["planning.stp3.l2_avg"] == pytest.approx(metrics["val"]["nominal-val"]["planning.stp3.l2_avg"],
                                                           rel=1e-5)
    assert "L2 (m) [uniad]" in capsys.readouterr().out


def test_resume_continues_the_epoch_count(dataset, tmp_path):
    run = tmp_path / "pre"
    args = ["pretrain", "--out", str(run), "--set", f"data={dataset}", "--set", "progress=false", *TINY_MODEL]
    assert main([*args, "--set", "optim.epochs=1"]) == 0
    assert main([*args, "--set", "optim.epochs=3", "--resume"]) == 0
    metrics = json.loads((run / "metrics.json").read_text())
    assert [h["epoch"] for h in metrics["history"]] == [1, 2, 3] and metrics["steps"] == 3
