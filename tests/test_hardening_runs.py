"""Issue #17.5: a finished run is never rewritten by a resume, nor overwritten by a fresh run without consent."""

from __future__ import annotations

import json

from test_reliability import synthetic_dataset

from focalad_rl.cli import main

TINY = ["--set", "model.hidden_dim=16", "--set", "model.heads=2", "--set", "model.encoder_layers=1",
        "--set", "optim.epochs=1", "--set", "optim.batch_size=4", "--set", "threads=1", "--set", "device=cpu",
        "--set", "progress=false"]


def test_finished_pretrain_is_kept_by_resume_and_refused_without_overwrite(tmp_path, capsys):
    data = synthetic_dataset(tmp_path / "data", n_train=8, n_val=4)
    out = tmp_path / "run"
    args = ["pretrain", "--set", f"data={data}", *TINY, "--out", str(out)]
    assert main(args) == 0
    metrics = out / "metrics.json"
    first = metrics.read_text()
    assert json.loads(first)["train_loss"] is not None and json.loads(first)["samples_per_s"] > 0
    weights = (out / "checkpoints" / "last" / "model.safetensors").read_bytes()
    config = (out / "config.yaml").read_text()
    capsys.readouterr()

    assert main([*args, "--resume"]) == 0  # lands on the finished checkpoint
    assert "already finished 1 epochs" in capsys.readouterr().out
    assert metrics.read_text() == first  # not rewritten with train_loss null and 0 samples/s

    assert main([*args, "--set", "seed=5"]) == 2  # a fresh run into the finished directory
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(out) in err and "--resume" in err and "--overwrite" in err
    assert "metrics.json" in err and "checkpoints/last" in err
    assert metrics.read_text() == first and (out / "config.yaml").read_text() == config
    assert (out / "checkpoints" / "last" / "model.safetensors").read_bytes() == weights

    assert main([*args, "--set", "seed=5", "--overwrite"]) == 0  # explicit consent replaces it
    assert json.loads(metrics.read_text())["seed"] == 5
    assert (out / "checkpoints" / "last" / "model.safetensors").read_bytes() != weights


def test_finetune_into_an_existing_run_is_refused_before_any_work(tmp_path, capsys):
    out = tmp_path / "ft"
    (out / "checkpoints" / "last").mkdir(parents=True)
    (out / "metrics.json").write_text("{}")
    code = main(["finetune", "--init", str(tmp_path / "nowhere"), "--set", "device=cpu", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "already holds a run" in err
    assert not (out / "config.yaml").exists()  # refused before the CLI saved anything
