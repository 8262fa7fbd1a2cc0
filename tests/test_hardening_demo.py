"""Issue #17.7: the demo runs from any directory (shipped assets from the repo, caches in the run directory) and
rendering prints no XDG_RUNTIME_DIR noise."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from focalad_rl.cli import main
from focalad_rl.commands import demo

ROOT = Path(__file__).resolve().parents[1]


def test_demo_from_another_directory_finds_the_shipped_checkpoints(tmp_path, monkeypatch, capsys):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    seen = {}

    def collect(config, budget, root):
        seen["data"] = root
        return root

    def finetune(config, budget, data, out):
        seen["pretrained"] = config.pretrained
        return out / "checkpoints" / "last"

    def report(config, budget, data, finetuned, baselines, out):
        seen.update(baselines=baselines, cache=config.cache_dir, report=out)
        return {"findings": []}

    monkeypatch.setattr(demo, "collect_data", collect)
    monkeypatch.setattr(demo, "finetune_briefly", finetune)
    monkeypatch.setattr(demo, "write_report", report)
    out = tmp_path / "demo-out"
    assert main(["demo", "--quick", "--out", str(out), "--set", "progress=false"]) == 0, capsys.readouterr().err
    assert seen["pretrained"] == str(ROOT / "pretrained" / "focalad-highway")
    assert seen["baselines"] == {"focalad-highway-ppo": str(ROOT / "pretrained" / "focalad-highway-ppo")}
    assert Path(seen["cache"]) == out / "cache"  # not reports/.cache under whatever directory the user is in
    assert seen["data"] == out / "data" and seen["report"] == out / "report"
    assert not any(elsewhere.iterdir()), "nothing written into the working directory"


def test_a_relative_path_under_the_working_directory_wins(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "pretrained" / "focalad-highway").mkdir(parents=True)
    assert demo.shipped_path("pretrained/focalad-highway") == Path("pretrained/focalad-highway")
    assert demo.shipped_path("no/such/dir") == Path("no/such/dir")  # the missing message names what was asked
    assert demo.shipped_path("pretrained/sparsedrive-highway") == ROOT / "pretrained" / "sparsedrive-highway"


RENDER = """
import gymnasium as gym
import focalad_rl.envs
from focalad_rl.process_setup import headless_display
env = gym.make("focalad/nominal-v0", render_mode="rgb_array", config={"duration": 1.0})
env.reset(seed=0)
with headless_display():
    frame = env.render()
print(frame.shape, float(frame.mean()) > 0)
"""


def test_rendering_prints_no_xdg_runtime_dir_error(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("XDG_RUNTIME_DIR", "SDL_VIDEODRIVER")}
    done = subprocess.run([sys.executable, "-c", RENDER], check=False, capture_output=True, text=True, env=env,
                          timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "(240, 800, 3) True"  # real frames, not black ones
    assert "XDG_RUNTIME_DIR" not in done.stderr
