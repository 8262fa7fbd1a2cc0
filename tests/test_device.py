"""``--device auto|cpu|cuda`` on every subcommand that trains or evaluates; cuda without a GPU is one line."""

import pytest
import torch

from focalad_rl.cli import main

# the subcommands with a device, each with just the arguments argparse requires
COMMANDS = {
    "pretrain": [],
    "finetune": [],
    "evaluate": ["--checkpoint", "no-such-checkpoint", "--open-loop", "nominal-val"],
    "attention": ["--checkpoint", "no-such-checkpoint"],
    "baseline-sb3": [],
    "demo": [],
    "report": ["--before", "no-such-before", "--after", "no-such-after"],
}


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a GPU: --device cuda is valid here")
@pytest.mark.parametrize("command", list(COMMANDS))
def test_cuda_without_a_gpu_is_one_line_before_any_work(command, tmp_path, capsys):
    out = tmp_path / "run"
    assert main([command, *COMMANDS[command], "--device", "cuda", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "error: device 'cuda' requested but torch.cuda.is_available() is false on this machine"
    assert not out.exists(), "the device is checked before the run directory is made"


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_device_command_takes_the_flag(command, capsys):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    assert "--device {auto,cpu,cuda}" in capsys.readouterr().out


def test_the_flag_overrides_the_config_and_is_saved(tmp_path):
    """--device lands in config.yaml (what ran), not only in the run: checked on a cheap failing evaluate."""
    out = tmp_path / "run"
    assert main(["evaluate", "--checkpoint", str(tmp_path / "none"), "--open-loop", "nominal-val",
                 "--device", "cpu", "--set", "device=auto", "--out", str(out)]) == 2
    assert "device: cpu" in (out / "config.yaml").read_text()
