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
    def pooled(name: str, policy: str) -> str:
        table = json.loads((RESULTS / name).read_text())["closed_loop"]["policies"][policy]["table"]
        return pct_interval(table["adversarial"]["collision"]["rate"], table["adversarial"]["collision"]["ci"])

    assert f"rate {pooled('closed_loop_before.json', 'focalad-highway')} → " \
           f"{pooled('closed_loop_after.json', 'focalad-highway-ppo')}" in README
    assert pooled("sb3_discrete.json", "sb3-discrete") in README
