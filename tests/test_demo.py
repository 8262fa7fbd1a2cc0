"""``focalad-rl demo``: refuses plainly without the shipped checkpoint, and runs the whole pipeline end to end
on a tiny checkpoint with mini budgets passed through the config (collect → fine-tune → evaluate → report)."""

from __future__ import annotations

import json
from pathlib import Path

import torch
from conftest import TINY

from focalad_rl.checkpoint import save_checkpoint
from focalad_rl.cli import main
from focalad_rl.commands.demo import DemoConfig
from focalad_rl.config import load_config
from focalad_rl.model import FocalAD

MINI = {"train_episodes": 1, "val_episodes": 1, "adversarial_val_episodes": 1, "episode_duration": 7.0,
        "finetune_frames": 16, "frames_per_batch": 16, "minibatch_size": 8, "epochs": 1,
        "critic_warmup_iters": 1, "finetune_duration": 3.0, "closed_loop_episodes": 1,
        "closed_loop_duration": 3.0}


def test_demo_says_plainly_when_the_shipped_checkpoint_is_missing(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "demo"), "--set", f"pretrained={tmp_path / 'absent'}"]) == 2
    out = capsys.readouterr()
    assert "minutes at most" in out.out  # the time promise comes first
    assert f"{tmp_path / 'absent'} is missing" in out.err and "focalad-rl pretrain" in out.err
    assert not (tmp_path / "demo" / "data").exists(), "nothing ran"


def test_demo_yaml_is_the_dataclass_defaults():
    shipped = Path(__file__).resolve().parents[1] / "configs" / "demo.yaml"
    assert load_config(DemoConfig, shipped) == DemoConfig()
    assert DemoConfig().budgets.quick.minutes <= 3 and DemoConfig().budgets.full.minutes <= 10


def test_quick_demo_end_to_end_on_a_tiny_checkpoint(tmp_path, capsys):
    torch.manual_seed(0)
    pretrained = save_checkpoint(tmp_path / "pretrained", FocalAD(TINY).eval())
    torch.manual_seed(1)
    shipped_ppo = save_checkpoint(tmp_path / "pretrained-ppo", FocalAD(TINY).eval())
    budget = [a for k, v in MINI.items() for a in ("--set", f"budgets.quick.{k}={v}")]
    out = tmp_path / "demo"
    code = main(["demo", "--quick", "--out", str(out), "--set", f"pretrained={pretrained}",
                 "--set", f"baselines={{shipped-ppo: {shipped_ppo}, absent: {tmp_path / 'nothing'}}}",
                 "--set", "workers=1", "--set", "threads=1", "--set", "progress=false",
                 "--set", f"cache_dir={tmp_path / 'cache'}", *budget])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert printed.index("3 minutes at most") < printed.index("[1/4] collect")
    assert "[3/4] evaluate + report: done" in printed and "not shown: absent" in printed
    report = out / "report"
    assert f"report: {report / 'index.html'}" in printed
    m = json.loads((report / "metrics.json").read_text())
    assert m["order"] == ["before", "after", "shipped-ppo", "expert", "lookahead-expert", "idm-planner",
                          "idm-mobil-planner", "escape-rule", "constant-velocity"]  # every table's references
    assert m["policies"]["before"]["source"] == str(pretrained)
    assert m["policies"]["after"]["source"] == str(out / "finetune" / "checkpoints" / "last")
    assert m["training"]["run"] == str(out / "finetune")
    history = json.loads((out / "finetune" / "metrics.json").read_text())["history"]
    assert [h["frames"] for h in history] == [16]
    assert set(m["open_loop"]) == {"before", "after", "shipped-ppo"}
    assert (report / "index.html").is_file() and (report / "figures" / "training_curves.png").is_file()
    assert m["findings"] and all(f["text"] in (report / "report.md").read_text() for f in m["findings"])
