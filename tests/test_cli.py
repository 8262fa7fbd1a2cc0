"""The CLI: subcommands listed, unknown config keys refused by name, package layout."""

import importlib
import subprocess
import sys
import types

import pytest

from focalad_rl import cli
from focalad_rl.cli import COMMANDS, main


def test_help_lists_every_subcommand(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in ("collect", "pretrain", "finetune", "evaluate", "report", "demo", "bench"):
        assert name in out
    assert {"collect", "pretrain", "finetune", "evaluate", "report", "demo", "bench"} <= set(COMMANDS)


def test_unknown_config_key_exits_nonzero_naming_it(capsys, tmp_path):
    assert main(["demo", "--out", str(tmp_path / "r"), "--set", "nope.x=1"]) == 2
    err = capsys.readouterr().err
    assert "nope" in err and len(err.strip().splitlines()) == 1


def test_python_dash_m_works(tmp_path):
    res = subprocess.run([sys.executable, "-m", "focalad_rl", "--help"], capture_output=True, text=True,
                         cwd=tmp_path, check=False)
    assert res.returncode == 0 and "finetune" in res.stdout


def test_subpackages_are_mapped_not_top_level(tmp_path):
    code = ("import importlib.util as u, focalad_rl.envs, focalad_rl.algos;"
            "print(u.find_spec('envs') is None or 'site-packages' in (u.find_spec('envs').origin or ''),"
            " u.find_spec('algos') is None or 'site-packages' in (u.find_spec('algos').origin or ''))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["True", "True"]


def test_a_damaged_checkpoint_is_one_line_not_a_traceback(capsys, tmp_path):
    (tmp_path / "ck").mkdir()
    (tmp_path / "ck" / "config.json").write_text("{not json")
    assert main(["evaluate", "--checkpoint", str(tmp_path / "ck"), "--open-loop", "nominal-val",
                 "--out", str(tmp_path / "ev")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "config.json: not valid JSON" in err and len(err.splitlines()) == 1


@pytest.mark.parametrize("error", ["focalad_rl.checkpoint:CheckpointError", "focalad_rl.data.shards:DatasetError",
                                   "focalad_rl.scene:SceneError",
                                   "focalad_rl.evaluation.scenario_file:ScenarioFileError"])
def test_every_input_error_is_one_line_and_exit_2(error, monkeypatch, tmp_path, capsys):
    """The CLI recognises bad input by its class (config.InputError), not by a list of class names."""
    module_name, class_name = error.split(":")
    cls = getattr(importlib.import_module(module_name), class_name)
    fake = types.ModuleType("fake_command")

    def run(args, config, run_dir):
        raise cls("bad.json: key 'x' = 3 is out of range [0, 1]")

    fake.run = run
    monkeypatch.setitem(sys.modules, "fake_command", fake)
    monkeypatch.setitem(cli.COMMANDS, "fake", cli.Command("fake_command", "a command that gets bad input"))
    assert cli.main(["fake", "--out", str(tmp_path / "run")]) == 2
    assert capsys.readouterr().err == "error: bad.json: key 'x' = 3 is out of range [0, 1]\n"
