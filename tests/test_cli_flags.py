"""One flag spelling across commands (#16 item 6): ``--baselines POLICY|LABEL=POLICY`` means the same in evaluate and
report (one parser, one default-label rule), mine's episode length is a config key as finetune's, and a removed flag
is refused in one line that says what to write instead."""

from __future__ import annotations

from pathlib import Path

import pytest

from focalad_rl import cli
from focalad_rl.cli import main
from focalad_rl.commands import report as report_command
from focalad_rl.commands.evaluate import parse_baselines
from focalad_rl.evaluation.mining import SEED_RANGES
from focalad_rl.evaluation.policies import SB3Policy
from focalad_rl.evaluation.scenario_file import load_scenario_file
from focalad_rl.report.results import PolicySpec

ROOT = Path(__file__).resolve().parents[1]
PRETRAINED = ROOT / "pretrained" / "focalad-highway"
PPO = ROOT / "pretrained" / "focalad-highway-ppo"


def _baselines_action(name: str):
    parser = cli._sub_parser(name, cli._load(name))
    return next(a for a in parser._actions if "--baselines" in a.option_strings)


def test_evaluate_and_report_spell_baselines_alike():
    evaluate, report = _baselines_action("evaluate"), _baselines_action("report")
    for field in ("nargs", "metavar", "help", "default", "dest"):
        assert getattr(evaluate, field) == getattr(report, field), field
    assert type(evaluate) is type(report)


def test_a_row_is_its_label_or_the_policys_own_name():
    parsed = parse_baselines(["expert", "ref=idm-planner", str(PPO), f"shipped={PRETRAINED}"])
    assert [(word, policy.name) for word, policy in parsed] == [
        ("expert", "expert"), ("idm-planner", "ref"), (str(PPO), "focalad-highway-ppo"),
        (str(PRETRAINED), "shipped")]


@pytest.mark.parametrize(("items", "expect"), [
    (["=expert"], "'=expert': write POLICY or LABEL=POLICY"),
    (["ref="], "'ref=': write POLICY or LABEL=POLICY"),
    (["no-such-policy"], "'no-such-policy'"),
    (["expert", "expert"], "row name 'expert' is taken by expert; name the row with LABEL=POLICY"),
    ([str(PRETRAINED)], "row name 'focalad-highway' is taken by --checkpoint"),
])
def test_a_bad_baseline_is_one_line(items, expect):
    with pytest.raises(ValueError) as err:
        parse_baselines(items, taken={"focalad-highway": "--checkpoint"})
    assert "\n" not in str(err.value) and expect in str(err.value)


def test_evaluate_refuses_a_baseline_row_named_like_the_checkpoint(tmp_path, capsys):
    assert main(["evaluate", "--checkpoint", str(PRETRAINED), "--closed-loop", "nominal", "--baselines",
                 str(PRETRAINED), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "taken by --checkpoint" in err


def test_report_reads_baselines_as_evaluate_does(tmp_path, monkeypatch, capsys):
    seen = {}

    def fake_report(before, after, baselines, *args, **kwargs):
        seen.update(baselines)
        return {"findings": []}

    monkeypatch.setattr(report_command, "build_report", fake_report)
    assert main(["report", "--before", str(PRETRAINED), "--after", str(PPO), "--baselines", str(PPO),
                 "mobil=idm-mobil-planner", "--out", str(tmp_path / "r")]) == 0
    assert seen == {"focalad-highway-ppo": str(PPO), "mobil": "idm-mobil-planner"}


@pytest.mark.parametrize(("argv", "message"), [
    (["report", "--before", "a", "--after", "b", "--baseline", "x=y"],
     "error: focalad-rl report: --baseline was removed; write --baselines POLICY|LABEL=POLICY ... (as evaluate)"),
    (["mine", "--policy", "expert", "--base-seeds", "600000:600001", "--duration", "3"],
     "error: focalad-rl mine: --duration was removed; write --set duration=SECONDS (a config key, as finetune's)"),
])
def test_a_removed_flag_says_what_to_write_in_one_line(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as code:
        main([*argv, "--out", str(tmp_path / "out")])
    assert code.value.code == 2 and capsys.readouterr().err.strip() == message
    assert not (tmp_path / "out").exists()


def test_mine_takes_duration_and_device_from_its_config_and_defaults_its_file_to_the_run_dir(
        tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    seed = SEED_RANGES["held-out"][0]
    assert main(["mine", "--policy", "constant-velocity", "--scenarios", "sudden-brake", "--base-seeds",
                 f"{seed}:{seed + 1}", "--budget", "1", "--set", "duration=4", "--device", "cpu",
                 "--name", "t"]) == 0
    data = load_scenario_file(tmp_path / "runs" / "mine" / "t" / "hard.json")  # no --out: in the run directory
    assert data["search"]["duration"] == 4.0
    saved = (tmp_path / "runs" / "mine" / "t" / "config.yaml").read_text()
    assert "duration: 4.0" in saved and "device: cpu" in saved
    assert main(["mine", "--policy", "constant-velocity", "--base-seeds", f"{seed}:{seed + 1}", "--set",
                 "duration=0.5", "--name", "u"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "duration" in err[0] and "[1.0, 300.0]" in err[0]


def test_report_takes_an_sb3_run_directory_as_evaluate_does(tmp_path):
    (tmp_path / SB3Policy.SPEC_FILE).write_text("{}")
    (tmp_path / SB3Policy.WEIGHTS_FILE).write_bytes(b"weights")
    spec = PolicySpec.from_source("sb3", "baseline", str(tmp_path))
    assert spec.kind == "sb3" and set(spec.fingerprint()) == {"kind", "weights_sha256", "spec_sha256"}
    assert PolicySpec.from_source("m", "baseline", "idm-mobil-planner").kind == "reference"
