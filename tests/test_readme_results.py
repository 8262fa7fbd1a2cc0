"""The README's and docs/results/summary.md's results quote the committed result files (a changed result must
change them too). Prose is compared with its line breaks and runs of spaces folded, so rewrapping a paragraph never
fails a test; the numbers and the words tying each to its policy do."""

import importlib.util
import json
import math
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
SUMMARY = (RESULTS / "summary.md").read_text()  # the results with their commands; the README a few sentences
FLAT = " ".join(SUMMARY.split())  # prose checks ignore line breaks
README = " ".join((ROOT / "README.md").read_text().split())


def _script():
    spec = importlib.util.spec_from_file_location("readme_results", ROOT / "scripts" / "readme_results.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_generated_tables_are_current():
    """Every page's tables are exactly what scripts/readme_results.py makes of the committed files."""
    module = _script()
    assert set(module.PAGES[module.SUMMARY]) == set(module.BLOCKS)  # the summary holds every table
    for page, names in module.PAGES.items():
        text = page.read_text()
        for name in names:
            assert module.marked(name, module.BLOCKS[name]()) in text, \
                f"{page.relative_to(ROOT)} block '{name}' is stale: run scripts/readme_results.py --write"
    assert "| focalad-highway | " in module.closed_loop_block() and "| lookahead-expert | " in module.closed_loop_block()


def test_fast_simulation_ratios_match_the_benchmark_output():
    lines = [json.loads(x) for x in (RESULTS / "env_speed.jsonl").read_text().splitlines() if x.strip()]
    summary = next(x for x in lines if x.get("summary"))
    ratios = [x["env_ratio"] for x in lines if not x.get("summary")]
    assert f"geometric mean {summary['env_ratio_geomean']:.2f}×" in FLAT
    assert f"{min(ratios):.2f}×" in SUMMARY and f"{max(ratios):.2f}×" in FLAT
    assert math.isclose(summary["env_ratio_min"], min(ratios))


def test_open_loop_numbers_match_the_shipped_evaluations():
    def l2(name: str, split: str) -> str:
        scored = json.loads((RESULTS / f"open_loop_{name}.json").read_text())["open_loop"]
        return f"{scored[split]['planning.stp3.l2_avg']:.3f}"

    assert f"nominal-val L2 avg {l2('focalad-highway', 'nominal-val')} m (FocalAD) and " \
           f"{l2('sparsedrive-highway', 'nominal-val')} m (baseline)" in FLAT
    assert f"adversarial-val {l2('focalad-highway', 'adversarial-val')} vs " \
           f"{l2('sparsedrive-highway', 'adversarial-val')} m" in FLAT


def test_ppo_throughput_matches_the_benchmark_output():
    lines = [json.loads(x) for x in (RESULTS / "ppo_speed.jsonl").read_text().splitlines() if x.strip()]
    summary = next(x for x in lines if x.get("summary"))
    runs = {x["run"]: x["frames_per_s"] for x in lines if "run" in x}
    assert f"runs at {runs['focalad']:.1f} frames/s in one process" in FLAT
    assert f"and {runs['focalad_multisync']:.1f} frames/s with two collector workers" in FLAT
    assert f"{summary['ratio_single_vs_sb3_fast']:.2f}× and {summary['ratio_vs_sb3_fast']:.2f}× SB3 on our fast" in FLAT
    assert f"({runs['sb3_fast']:.1f} frames/s, same envs and cores" in FLAT


def test_the_readme_results_are_the_test_block():
    """The README's Results: the generated test-block table (checked above) over files that really are the test
    block at 100 episodes per scenario, each logged in test_log.jsonl; no validation number quoted."""
    module = _script()
    log = [json.loads(x) for x in (RESULTS / "test_log.jsonl").read_text().splitlines() if x.strip()]
    logged = {(entry["difficulty"], p["name"]) for entry in log for p in entry["policies"]}
    for difficulty, files in module.TEST_FILES.items():
        for name in files:
            if not (RESULTS / name).is_file():
                continue
            block = module.read_json(RESULTS / name)["closed_loop"]
            assert block["protocol"]["block"] == "test" and block["protocol"]["episodes_per_scenario"] == 100
            assert block["protocol"]["difficulty"] == float(difficulty)
            for policy in block["policies"]:
                assert (float(difficulty), policy) in logged, f"{name}: {policy} is not in the test log"
    for phrase in ("closed-loop seeds 800000–800099, 100 episodes per scenario",
                   "[docs/results/test_log.jsonl](docs/results/test_log.jsonl)",
                   "[docs/results/README.md](docs/results/README.md)"):
        assert phrase in README, f"README.md no longer says: {phrase}"
    assert "closed_loop_d" not in README  # the validation tables stay in docs/results/summary.md
