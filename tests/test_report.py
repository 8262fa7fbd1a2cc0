"""``focalad-rl report`` on two tiny checkpoints with tiny budgets: every file, numbers that match
metrics.json, cache reuse, the headline first, episode pairing on hand-made inputs, training curves with every
logged point, and the HTML rendered in headless Chromium (the findings' rules: tests/test_report_findings.py)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import pytest
import torch
from conftest import TINY

from focalad_rl.checkpoint import save_checkpoint
from focalad_rl.cli import main
from focalad_rl.model import FocalAD
from focalad_rl.report.curves import CURVES, missing_curves, plotted_curves, read_training_curves
from focalad_rl.report.qualitative import contrasting_episodes
from focalad_rl.report.results import REFERENCES

BUDGET = ["--set", "closed_loop.episodes_per_scenario=1", "--set", "closed_loop.duration=3.0",
          "--set", "threads=1", "--set", "qualitative.pixels_per_m=4", "--set", "qualitative.strip_frames=2"]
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
    (logs / "explained_variance.csv").write_text("16,nan\n32,nan\n48,nan\n")  # never finite: said, not drawn
    (logs / "warmup.csv").write_text("16,1.0\n32,0.0\n48,0.0\n")
    assert main(report_args(root, root / "out")) == 0
    return {"root": root, "out": root / "out"}


def report_args(root, out) -> list[str]:
    return ["report", "--before", str(root / "before"), "--after", str(root / "after"),
            "--data", str(root / "data"), "--run", str(root / "run"), "--out", str(out),
            "--set", f"cache_dir={root / 'cache'}", *BUDGET]


def test_report_writes_every_file(workspace):
    out = workspace["out"]
    for name in ("metrics.json", "report.md", "index.html", "config.yaml", "figures/headline.png",
                 "figures/training_curves.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    m = json.loads((out / "metrics.json").read_text())
    assert m["order"] == ["before", "after", *REFERENCES]
    assert {"expert", "constant-velocity"} <= set(REFERENCES)
    assert set(m["open_loop"]) == {"before", "after"} and set(m["open_loop"]["before"]) == {"nominal-val",
                                                                                          "adversarial-val"}
    seeds = {name: [(r["scenario"], r["seed"]) for r in p["records"]] for name, p in
             m["closed_loop"]["policies"].items()}
    assert len(set(map(tuple, seeds.values()))) == 1 and len(seeds["before"]) == 6  # same episodes for all
    assert m["training"]["source"] == "csv" and m["training"]["curves"]["episode_return"] == [[32.0, 1.25],
                                                                                           [48.0, 2.0]]
    assert m["training"]["curves"]["explained_variance"] == []
    assert m["qualitative"], "a contrasting or example episode is shown"
    for case in m["qualitative"]:
        assert case["replay_matches"], case
        assert all((out / path).is_file() for path in case["files"].values())
        assert set(case["files"]) == {"animation", "strip"}
    assert m["cache"]["misses"] == {"open_loop": 4, "closed_loop": len(m["order"])} and not m["cache"]["hits"]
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
    assert [f["id"] for f in m["findings"]][:2] == ["closed_loop.adversarial.failure",
                                                   "closed_loop.nominal.failure"]
    assert m["headline"] in report and _html_text(m["headline"]) in page
    tables = {name: p["table"] for name, p in m["closed_loop"]["policies"].items()}
    rows = _table_rows(report, "| Scenario | n | before failure")
    parts = _table_rows(report, "| Scenario | n | before collision / off-road")
    for scenario in m["closed_loop"]["protocol"]["scenarios"]:
        for name, cell, part in zip(m["order"], rows[scenario][1:], parts[scenario][1:]):
            entry = tables[name]["scenarios"][scenario]
            assert cell == _rate(entry["failure"]), (scenario, name)
            assert f"<td class=\"num\">{cell}</td>" in page
            assert part == f"{100 * entry['collision']['rate']:.1f} / {100 * entry['off_road']['rate']:.1f}"
    planning = _table_rows(report, "| Method | L2 (m) [stp3] 1s")  # first one: nominal-val
    before = m["open_loop"]["before"]["nominal-val"]
    horizons = ("1s", "2s", "3s", "avg")
    assert planning["before"][:4] == [f"{before[f'planning.stp3.l2_{h}']:.2f}" for h in horizons]
    assert "L2 (m) [uniad] 1s" in report
    abilities = _table_rows(report, "| Policy | yield to a cut-in")
    assert abilities["after"][-1] == f"{100 * tables['after']['abilities']['mean']:.1f}"


def test_second_report_reuses_the_cache(workspace, monkeypatch):
    import focalad_rl.report.results

    def refuse(*args, **kwargs):
        raise AssertionError("re-evaluated although the cache holds this result")

    # where the report looks them up (it imports the names, so patching their home modules would guard nothing)
    monkeypatch.setattr(focalad_rl.report.results, "compare_closed_loop", refuse)
    monkeypatch.setattr(focalad_rl.report.results, "evaluate_checkpoint", refuse)
    first = json.loads((workspace["out"] / "metrics.json").read_text())
    assert main(report_args(workspace["root"], workspace["root"] / "again")) == 0
    again = json.loads((workspace["root"] / "again" / "metrics.json").read_text())
    assert again["cache"]["hits"] == {"open_loop": 4, "closed_loop": len(first["order"])}
    assert not again["cache"]["misses"]
    assert again["findings"] == first["findings"] and again["closed_loop"] == first["closed_loop"]
    assert again["timing_s"]["closed_loop"] < first["timing_s"]["closed_loop"]


def test_after_seeds_make_open_loop_findings_use_the_seed_spread(workspace):
    root = workspace["root"]
    # a second "training seed" identical to before: the after seeds' range then holds before's value
    assert main([*report_args(root, root / "seeds"), "--after-seed", str(root / "before")]) == 0
    m = json.loads((root / "seeds" / "metrics.json").read_text())
    assert m["order"][:3] == ["before", "after", "after-seed1"]
    assert "after-seed1" in m["open_loop"] and "after-seed1" not in m["closed_loop"]["policies"]
    opened = [f for f in m["findings"] if f["section"] == "open loop"]
    assert opened and all(f["test"]["name"] == "seed spread" and f["test"]["seeds"] == [1, 2] for f in opened)
    assert all(f["change"] in ("no significant change", "undefined") for f in opened)
    l2 = next(f for f in opened if f["id"] == "open_loop.nominal-val.l2_avg")
    before, after = (m["open_loop"][n]["nominal-val"]["planning.stp3.l2_avg"] for n in ("before", "after"))
    assert l2["after"] == pytest.approx((before + after) / 2) and "within the seed spread" in l2["text"]
    assert "| after-seed1 |" in (root / "seeds" / "report.md").read_text()


def test_bad_baseline_is_one_line_error(workspace, capsys):
    root = workspace["root"]
    for word, expect in (("no-such-policy", "'no-such-policy'"), ("=expert", "write POLICY or LABEL=POLICY"),
                         ("after=idm-planner", "row name 'after' is taken")):
        assert main(["report", "--before", str(root / "before"), "--after", str(root / "after"), "--baselines",
                     word, "--out", str(root / "bad")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and expect in err, err
    with pytest.raises(SystemExit, match="2"):  # the old spelling: removed, says what to write (argparse's exit)
        main(["report", "--before", str(root / "before"), "--after", str(root / "after"), "--baseline",
              "x=idm-planner", "--out", str(root / "bad")])
    assert capsys.readouterr().err.strip() == ("error: focalad-rl report: --baseline was removed; write "
                                               "--baselines POLICY|LABEL=POLICY ... (as evaluate)")
    assert main(["report", "--before", str(root / "before"), "--after", str(root / "nowhere"),
                 "--out", str(root / "bad")]) == 2
    assert main(["report", "--before", str(root / "before"), "--after", str(root / "after"), "--data",
                 str(root / "data"), "--set", "open_loop_splits=[nominal-train, test]",
                 "--out", str(root / "bad")]) == 2
    assert "no split 'test'" in capsys.readouterr().err


def test_report_opens_with_the_headline_and_says_what_it_left_out(workspace):
    out = workspace["out"]
    m = json.loads((out / "metrics.json").read_text())
    report = (out / "report.md").read_text()
    sections = [line for line in report.splitlines() if line.startswith("## ")]
    assert sections[:3] == ["## Headline", "## Replayed episodes: what the planner saw and did",
                            "## Findings: before → after"]
    headline = report.split("## Headline")[1].split("## ")[0]
    assert f"**{m['headline']}**" in headline and "(figures/headline.png)" in headline
    assert m["headline"].startswith("Failure rate")
    # the tiny planners never collide open loop: the all-zero panel and columns are replaced by a line
    zero = all(not r[split]["planning.stp3.collision_avg"] for r in m["open_loop"].values() for split in r)
    if zero:
        assert "open_loop" not in _drawn_panels(m) and "No open-loop IncreaseRate panel" in report
        assert "Planning collision is 0 at every horizon for every policy on this split" in report
    not_drawn = report.split("Not drawn, no finite value logged: ")[1].split(".\n")[0]
    assert CURVES["eval_deterministic_failure_rate"] in not_drawn  # the tiny run ends inside the critic warm-up
    animation = m["qualitative"][0]
    width, height = animation["frame_size"]
    assert width >= 2 * 2 * 15 * 4 and height >= (65 + 20) * 4, "two ego views of 30 m x 85 m at 4 px/m"


def _drawn_panels(m: dict) -> list[str]:
    from focalad_rl.report.figures import empty_panel

    return [p for p, rows in m["increase_rate"].items() if not empty_panel(rows)]


def test_contrasting_episodes_pair_by_scenario_and_seed_on_failure():
    def rec(scenario, seed, failed):
        return {"scenario": scenario, "seed": seed, "episode": seed - 500, "collided": False, "failure": failed}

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
    assert [name for name, _ in plotted_curves(curves)] == ["episode_return", "collision_rate", "kl_prior"]
    # not logged: said, not drawn
    assert missing_curves(curves) == [CURVES[k] for k in ("eval_deterministic_failure_rate",
                                                          "eval_stochastic_failure_rate", "explained_variance",
                                                          "executed_acceleration")]
    history[1]["failure_rate"] = 0.25  # a run that logs failure: its panel replaces the collision one
    (tmp_path / "metrics.json").write_text(json.dumps({"history": history}))
    curves = read_training_curves(tmp_path)
    assert [name for name, _ in plotted_curves(curves)] == ["episode_return", "failure_rate", "kl_prior"]
    with pytest.raises(FileNotFoundError, match="finetune run directory"):
        read_training_curves(tmp_path / "nothing")


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed and `make test` could not install it "
                                              "(it needs apt-get as root); the headless-browser check needs it")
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
    first = re.search(r'<img src="data:image/png;base64,[^"]+" alt="([^"]+)"', dom)
    assert first and first.group(1).startswith("Failure rate per scenario"), "the headline figure comes first"
    assert 'class="lead"' in dom.split("<img")[0], "the headline sentence sits above the first picture"
    assert "data:image/gif;base64," in dom, "the replayed episode is an animation"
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
