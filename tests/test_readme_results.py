"""The README's results quote the committed result files (a changed result must change the README too)."""

import json
import math
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
RESULTS = ROOT / "docs" / "results"


def pct_interval(rate: float, ci) -> str:
    return f"{round(100 * rate)}% [{round(100 * ci[0])}, {round(100 * ci[1])}]"


def test_bite_table_matches_the_benchmark_output():
    summary = json.loads((RESULTS / "scenario_bite.json").read_text())["summary"]
    for scenario, row in summary.items():
        cv, expert = row["constant-velocity"], row["expert"]
        line = (f"| {scenario} | {pct_interval(cv['collision_rate'], cv['ci95'])} | "
                f"{pct_interval(expert['collision_rate'], expert['ci95'])} |")
        assert line in README, line


def test_fast_simulation_ratios_match_the_benchmark_output():
    lines = [json.loads(x) for x in (RESULTS / "env_speed.jsonl").read_text().splitlines() if x.strip()]
    summary = next(x for x in lines if x.get("summary"))
    ratios = [x["env_ratio"] for x in lines if not x.get("summary")]
    assert f"geometric mean {summary['env_ratio_geomean']:.2f}×" in README
    assert f"{min(ratios):.2f}×" in README and f"{max(ratios):.2f}×" in README
    assert math.isclose(summary["env_ratio_min"], min(ratios))


def test_finetuning_numbers_match_the_closed_loop_outputs():
    def table(name: str, policy: str) -> dict:
        return json.loads((RESULTS / name).read_text())["closed_loop"]["policies"][policy]["table"]

    def pooled(name: str, policy: str) -> str:
        adversarial = table(name, policy)["adversarial"]["collision"]
        return pct_interval(adversarial["rate"], adversarial["ci"])

    def nominal(name: str, policy: str) -> str:
        collision = table(name, policy)["scenarios"]["nominal"]["collision"]
        return pct_interval(collision["rate"], collision["ci"])

    before = pooled("closed_loop_before.json", "focalad-highway")
    after = [round(100 * table("closed_loop_after.json", f"focalad-highway-ppo-s{s}")["adversarial"]["collision"]
                   ["rate"]) for s in range(3)]
    assert f"pooled adversarial collision rate {before} before, {after[0]}/{after[1]}/{after[2]}% after" in README
    assert f"collides in\n{before} of adversarial and {nominal('closed_loop_before.json', 'focalad-highway')}" \
           in README
    assert f"{pooled('closed_loop_before.json', 'sparsedrive-highway')} adversarial" in README
    assert pooled("sb3_discrete.json", "sb3-discrete") in README


def test_open_loop_numbers_match_the_shipped_evaluations():
    def l2(name: str, split: str) -> str:
        scored = json.loads((RESULTS / f"open_loop_{name}.json").read_text())["open_loop"]
        return f"{scored[split]['planning.stp3.l2_avg']:.3f}"

    assert f"nominal-val L2 avg {l2('focalad-highway', 'nominal-val')} m (FocalAD) and " \
           f"{l2('sparsedrive-highway', 'nominal-val')} m (baseline)" in README
    assert f"adversarial-val {l2('focalad-highway', 'adversarial-val')} vs " \
           f"{l2('sparsedrive-highway', 'adversarial-val')} m" in README


def test_ppo_throughput_matches_the_benchmark_output():
    lines = [json.loads(x) for x in (RESULTS / "ppo_speed.jsonl").read_text().splitlines() if x.strip()]
    summary = next(x for x in lines if x.get("summary"))
    runs = {x["run"]: x["frames_per_s"] for x in lines if "run" in x}
    assert f"{summary['ratio_vs_sb3_stock']:.2f}× the frames/s" in README
    assert f"({runs['focalad']:.1f} vs {runs['sb3_stock']:.1f} frames/s" in README
    assert f"{summary['ratio_vs_sb3_fast']:.2f}× SB3 on our fast" in README
