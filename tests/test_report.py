"""``focalad-rl report`` on two tiny checkpoints with tiny budgets: every file, numbers that match
metrics.json, cache reuse, findings and episode pairing on hand-made inputs, and the HTML rendered in headless
Chromium."""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import pytest
import torch

from focalad_rl.checkpoint import save_checkpoint
from focalad_rl.cli import main
from focalad_rl.metrics.closed_loop import rate_with_interval
from focalad_rl.model import FocalAD, ModelConfig
from focalad_rl.report.curves import read_training_curves
from focalad_rl.report.findings import closed_loop_findings
from focalad_rl.report.qualitative import contrasting_episodes

TINY = ModelConfig(hidden_dim=16, heads=2, encoder_layers=1)
BUDGET = ["--set", "closed_loop.episodes_per_scenario=1", "--set", "closed_loop.duration=3.0",
          "--set", "threads=1", "--set", "qualitative.scale=0.5", "--set", "qualitative.strip_frames=2"]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
#: the documented way to check a report in a real browser (also in the README of issue 6's report)
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run"]


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """A tiny dataset, two tiny checkpoints, a run directory with finetune-style CSV logs, one report."""
    root = tmp_path_factory.mktemp("report")
    torch.set_num_threads(1)
    assert main(["collect", "--out", str(root / "data"), "--set", "nominal_train.episodes=2",
                 "--set", "nominal_val.episodes=1", "--set", "adversarial_val.episodes=2",
                 "--set", "workers=1", "--set", "episode_duration=7.0", "--set", "progress=false"]) == 0
    for seed, name in enumerate(("before", "after")):
        torch.manual_seed(seed)
        save_checkpoint(root / name, FocalAD(TINY).eval())
    logs = root / "run" / "logs" / "finetune" / "scalars" / "train"
    logs.mkdir(parents=True)
    # torchrl's CSV logger format: "<frames>,<value>" per line; a resumed run appends (frame 32 twice)
    (logs / "episode_return.csv").write_text("16,nan\n32,1.5\n32,1.25\n48,2.0\n")
    (logs / "collision_rate.csv").write_text("16,nan\n32,0.5\n48,0.0\n")
    (logs / "kl_prior.csv").write_text("16,0.0\n32,0.01\n48,0.02\n")
    assert main(report_args(root, root / "out")) == 0
    return {"root": root, "out": root / "out"}


def report_args(root, out) -> list[str]:
    return ["report", "--before", str(root / "before"), "--after", str(root / "after"),
            "--data", str(root / "data"), "--run", str(root / "run"), "--out", str(out),
            "--set", f"cache_dir={root / 'cache'}", *BUDGET]


def test_report_writes_every_file(workspace):
    out = workspace["out"]
    for name in ("metrics.json", "report.md", "index.html", "config.yaml", "figures/increase_rate.png",
                 "figures/training_curves.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    m = json.loads((out / "metrics.json").read_text())
    assert m["order"] == ["before", "after", "expert", "constant-velocity"]
    assert set(m["open_loop"]) == {"before", "after"} and set(m["open_loop"]["before"]) == {"nominal-val",
                                                                                          "adversarial-val"}
    seeds = {name: [(r["scenario"], r["seed"]) for r in p["records"]] for name, p in
             m["closed_loop"]["policies"].items()}
    assert len(set(map(tuple, seeds.values()))) == 1 and len(seeds["before"]) == 6  # same episodes for all
    assert m["training"]["source"] == "csv" and m["training"]["curves"]["episode_return"] == [[32.0, 1.25],
                                                                                           [48.0, 2.0]]
    assert m["qualitative"], "a contrasting or example episode is shown"
    for case in m["qualitative"]:
        assert case["replay_matches"], case
        assert all((out / path).is_file() for path in case["files"].values())
    assert m["cache"]["misses"] == {"open_loop": 4, "closed_loop": 4} and not m["cache"]["hits"]
    json.loads((out / "metrics.json").read_text(), parse_constant=_reject)  # strict JSON, no NaN


def test_numbers_in_report_match_metrics_json(workspace):
    out = workspace["out"]
    m = json.loads((out / "metrics.json").read_text())
    report, page = (out / "report.md").read_text(), (out / "index.html").read_text()
    for f in m["findings"]:
        assert f["text"] in report and _html_text(f["text"]) in page
        if f["unit"] == "%" and f["before_ci"] is not None:  # each number in the sentence is the metric's own
            low, high = f["before_ci"]
            assert f"{100 * f['before']:.0f}% [{100 * low:.0f}, {100 * high:.0f}]" in f["text"]
            assert f"{100 * f['after']:.0f}% [{100 * f['after_ci'][0]:.0f}" in f["text"]
    assert [f["id"] for f in m["findings"]][:2] == ["closed_loop.adversarial.collision",
                                                   "closed_loop.nominal.collision"]
    tables = {name: p["table"] for name, p in m["closed_loop"]["policies"].items()}
    rows = _table_rows(report, "| Scenario | n | before collision")
    for scenario in m["closed_loop"]["protocol"]["scenarios"]:
        cells = rows[scenario]
        for name, cell in zip(m["order"], cells[1:]):
            entry = tables[name]["scenarios"][scenario]["collision"]
            assert cell == _rate(entry), (scenario, name)
            assert f"<td class=\"num\">{cell}</td>" in page
    planning = _table_rows(report, "| Method | L2 (m) [stp3] 1s")  # first one: nominal-val
    before = m["open_loop"]["before"]["nominal-val"]
    horizons = ("1s", "2s", "3s", "avg")
    assert planning["before"][:4] == [f"{before[f'planning.stp3.l2_{h}']:.2f}" for h in horizons]
    assert "L2 (m) [uniad] 1s" in report and "Col. (%) [stp3] avg" in report
    abilities = _table_rows(report, "| Policy | yield to a cut-in")
    assert abilities["after"][-1] == f"{100 * tables['after']['abilities']['mean']:.1f}"


def test_second_report_reuses_the_cache(workspace, monkeypatch):
    import focalad_rl.evaluate
    import focalad_rl.evaluation.closed_loop

    def refuse(*args, **kwargs):
        raise AssertionError("re-evaluated although the cache holds this result")

    monkeypatch.setattr(focalad_rl.evaluation.closed_loop, "compare_closed_loop", refuse)
    monkeypatch.setattr(focalad_rl.evaluate, "evaluate_checkpoint", refuse)
    first = json.loads((workspace["out"] / "metrics.json").read_text())
    assert main(report_args(workspace["root"], workspace["root"] / "again")) == 0
    again = json.loads((workspace["root"] / "again" / "metrics.json").read_text())
    assert again["cache"]["hits"] == {"open_loop": 4, "closed_loop": 4} and not again["cache"]["misses"]
    assert again["findings"] == first["findings"] and again["closed_loop"] == first["closed_loop"]
    assert again["timing_s"]["closed_loop"] < first["timing_s"]["closed_loop"]


def test_bad_baseline_is_one_line_error(workspace, capsys):
    root = workspace["root"]
    assert main(["report", "--before", str(root / "before"), "--after", str(root / "after"), "--baseline",
                 "no-equals-sign", "--out", str(root / "bad")]) == 2
    assert "NAME=CKPT" in capsys.readouterr().err
    assert main(["report", "--before", str(root / "before"), "--after", str(root / "nowhere"),
                 "--out", str(root / "bad")]) == 2
    assert main(["report", "--before", str(root / "before"), "--after", str(root / "after"), "--data",
                 str(root / "data"), "--set", "open_loop_splits=[nominal-train, test]",
                 "--out", str(root / "bad")]) == 2
    assert "no split 'test'" in capsys.readouterr().err


def test_findings_read_as_sentences_with_intervals_and_flag_regressions():
    def table(nominal: tuple[int, int], adversarial: tuple[int, int]) -> dict:
        rates = {k: rate_with_interval(*v) for k, v in (("nominal", nominal), ("adversarial", adversarial))}
        group = {"n": adversarial[1], "collision": rates["adversarial"], "success": rate_with_interval(
            adversarial[1] - adversarial[0], adversarial[1]), "driving_score": 0.5}
        return {"scenarios": {"nominal": {"n": nominal[1], "collision": rates["nominal"]}},
                "adversarial": group,
                "collision_increase_factor": rates["adversarial"]["rate"] / rates["nominal"]["rate"]}

    pairs = closed_loop_findings(table((2, 100), (30, 100)), table((5, 100), (12, 100)))
    findings = {f["id"]: f for f in pairs}
    fell = findings["closed_loop.adversarial.collision"]
    assert fell["text"] == ("Adversarial collision rate fell from 30% [22, 40] to 12% [7, 20] "
                            "(\u221218 pp, \u221260%).")
    assert fell["change"] == "improvement" and fell["conclusive"] is True
    rose = findings["closed_loop.nominal.collision"]
    assert rose["change"] == "regression"
    assert rose["text"].startswith("Regression: Nominal collision rate rose")
    assert "(+3 pp, +150%); the 95% intervals overlap." in rose["text"] and rose["conclusive"] is False
    # with the episodes themselves the collision findings carry McNemar's exact test on the changed episodes
    outcomes = {"before": [True] * 6 + [False] * 4, "after": [False] * 6 + [True] + [False] * 3}
    records = {who: [{"scenario": "cut-in", "seed": i, "collided": hit} for i, hit in enumerate(hits)]
               for who, hits in outcomes.items()}
    paired = closed_loop_findings(table((2, 100), (6, 10)), table((5, 100), (1, 10)), records["before"],
                                  records["after"])[0]
    assert paired["paired"] == {"episodes": 10, "fixed": 6, "newly_collide": 1,
                                "p_value": pytest.approx(0.125)}  # 2 * (1 + 7) / 2**7
    assert paired["text"].endswith("(\u221250 pp, \u221283%); paired over 10 episodes: 6 no longer collide, "
                                   "1 newly collide, exact McNemar p = 0.12.")
    assert paired["conclusive"] is False
    assert findings["closed_loop.collision_increase_factor"]["text"].startswith(
        "The collision increase factor (adversarial / nominal) fell from 15.00x to 2.40x (\u221284%)")


def test_contrasting_episodes_pair_by_scenario_and_seed():
    def rec(scenario, seed, collided):
        return {"scenario": scenario, "seed": seed, "episode": seed - 500, "collided": collided}

    before = [rec("cut-in", 500, True), rec("cut-in", 501, False), rec("merge", 500, True),
              rec("nominal", 500, True)]
    after = [rec("merge", 500, True), rec("cut-in", 501, True), rec("cut-in", 500, False),
             rec("nominal", 500, False)]
    cases = contrasting_episodes(before, after, max_per_kind=1)
    assert [(c["kind"], c["scenario"], c["seed"]) for c in cases] == [("fixed", "cut-in", 500),
                                                                      ("regressed", "cut-in", 501)]
    same = contrasting_episodes(before, before, max_per_kind=2)
    assert [(c["kind"], c["scenario"]) for c in same] == [("example", "cut-in")]
    assert contrasting_episodes(before, before, max_per_kind=2, fallback_example=False) == []


def test_training_curves_fall_back_to_metrics_history(tmp_path):
    history = [{"frames": 16, "episode_return": float("nan"), "collision_rate": 0.5, "kl_prior": 0.0},
               {"frames": 32, "episode_return": 2.0, "collision_rate": 0.0, "kl_prior": 0.01}]
    (tmp_path / "metrics.json").write_text(json.dumps({"history": history}))
    curves = read_training_curves(tmp_path)
    assert curves["source"] == "metrics.json" and curves["curves"]["episode_return"] == [[32.0, 2.0]]
    with pytest.raises(FileNotFoundError, match="finetune run directory"):
        read_training_curves(tmp_path / "nothing")


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install -y chromium); the "
                                              "headless-browser check of index.html needs it")
def test_index_html_renders_in_headless_chromium(workspace, tmp_path):
    page = workspace["out"] / "index.html"
    source = page.read_text()
    assert not re.search(r"""(src|href)=["']?(https?:|//)""", source), "index.html must not load anything"
    images = re.findall(r'<img src="([^"]+)"', source)
    embedded = ("data:image/png;base64,", "data:image/gif;base64,")
    assert images and all(src.startswith(embedded) for src in images)
    command = [CHROMIUM, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}"]
    dom = subprocess.run([*command, "--dump-dom", page.as_uri()], capture_output=True, text=True, timeout=60,
                         check=True).stdout
    assert dom.count("<table") == source.count("<table") >= 8
    decoded = re.search(r'data-images-decoded="(\d+)"', dom)
    assert decoded and int(decoded.group(1)) == len(images), "every embedded image decoded in the browser"
    shot = tmp_path / "page.png"
    subprocess.run([*command, "--window-size=1280,2000", f"--screenshot={shot}", page.as_uri()],
                   capture_output=True, timeout=60, check=True)
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 10_000


def _reject(name: str):
    raise ValueError(f"metrics.json holds {name}")


def _html_text(text: str) -> str:
    import html

    return html.escape(text)


def _rate(entry: dict) -> str:
    return f"{100 * entry['rate']:.1f} [{100 * entry['ci'][0]:.1f}, {100 * entry['ci'][1]:.1f}]"


def _table_rows(markdown: str, header_start: str) -> dict[str, list[str]]:
    """The first pipe table whose header starts with ``header_start``: {first cell: the other cells}."""
    lines = markdown.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header_start))
    rows = {}
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0]] = cells[1:]
    return rows
