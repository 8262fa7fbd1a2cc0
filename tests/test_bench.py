"""``focalad-rl bench``: a thin dispatcher over the scripts in benchmarks/."""

import json

import pytest

from focalad_rl.cli import main
from focalad_rl.commands import bench


def test_every_benchmark_word_names_a_script():
    for name in bench.SCRIPTS:
        assert bench.command(name, [])[1].endswith(f"benchmarks/{bench.SCRIPTS[name]}")
    assert set(bench.SCRIPTS) == {"env", "ppo", "model", "mine"}


def test_options_after_the_name_reach_the_script(tmp_path, capfd):
    out = tmp_path / "run"
    assert main(["bench", "--out", str(out), "model", "--help"]) == 0
    assert "usage: model_speed.py" in capfd.readouterr().out
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["benchmark"] == "model" and metrics["returncode"] == 0
    assert metrics["command"][-1] == "--help" and metrics["command"][0].endswith("benchmarks/model_speed.py")


def test_an_unknown_benchmark_is_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as done:
        main(["bench", "--out", str(tmp_path / "run"), "nope"])
    assert done.value.code == 2 and "invalid choice: 'nope'" in capsys.readouterr().err
