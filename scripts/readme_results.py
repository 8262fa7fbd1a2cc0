"""The generated result tables of docs/results/summary.md, from committed files under docs/results/ and
experiments/ (no number typed by hand); the README's short summary quotes the same functions' numbers
(tests/test_readme_results.py).

    .venv/bin/python scripts/readme_results.py            # print the blocks
    .venv/bin/python scripts/readme_results.py --write    # replace them in docs/results/summary.md
    .venv/bin/python scripts/readme_results.py --figure   # docs/results/failure_by_planner.png (the README's picture)

Each block sits between ``<!-- results:NAME -->`` and ``<!-- /results:NAME -->`` in the pages of :data:`PAGES`;
tests/test_readme_results.py checks that every page holds exactly what this script generates.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from focalad_rl.runs import read_json

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
EXPERIMENTS = ROOT / "experiments"  # the studies whose results the summary quotes
SHIPPED = EXPERIMENTS / "shipped_results" / "results"  # validation-block tables and raw outputs of the shipped planners
SUMMARY = RESULTS / "summary.md"
README = ROOT / "README.md"
#: the test block's files per difficulty (experiments/shipped_results/test_block.sh and the commands atop test_d1.0.md)
TEST_FILES = {"0.5": ("test_d0.5.json.gz",), "0.75": ("test_d0.75.json.gz",),
              "1.0": ("test_d1.0.json.gz", "test_d1.0_bounds.json.gz")}
#: row order of the test-block table: the shipped planners, the PPO-free references, the privileged ones
TEST_ROWS = ("focalad-highway", "focalad-highway-ppo", "sparsedrive-highway", "escape-rule", "idm-mobil-planner",
             "idm-planner", "lookahead-expert", "search-expert")
#: row order of the closed-loop table: the shipped planners, then the references (best first)
ROWS = ("focalad-highway", "sparsedrive-highway", "focalad-highway-ppo", "sb3-discrete", "sb3-trajectory",
        "idm-planner", "lookahead-expert", "expert", "constant-velocity")


def pct(rate: float, ci) -> str:
    return f"{100 * rate:.1f}% [{100 * ci[0]:.0f}, {100 * ci[1]:.0f}]"


def closed_loop_block() -> str:
    tables = {d: json.loads((SHIPPED / f"closed_loop_d{d}.json").read_text())["closed_loop"] for d in ("0.5", "1.0")}
    names = [n for n in ROWS if all(n in t["policies"] for t in tables.values())]
    lines = ["| policy | nominal, d 0.5 | adversarial, d 0.5 | nominal, d 1.0 | adversarial, d 1.0 |",
             "|---|---:|---:|---:|---:|"]
    for name in names:
        cells = []
        for t in tables.values():
            table = t["policies"][name]["table"]
            for group in (table["scenarios"]["nominal"], table["adversarial"]):
                cells.append(pct(group["failure"]["rate"], group["failure"]["ci"]))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def test_tables() -> dict[str, dict[str, dict]]:
    """difficulty → policy → its test-block table (``closed_loop.policies.<name>.table``), every file merged."""
    out: dict[str, dict[str, dict]] = {}
    for difficulty, files in TEST_FILES.items():
        out[difficulty] = {}
        for name in files:
            if (RESULTS / name).is_file():
                block = read_json(RESULTS / name)["closed_loop"]
                out[difficulty].update({k: v["table"] for k, v in block["policies"].items()})
    return out


def test_block() -> str:
    """Adversarial failure on the test block per planner and difficulty, nominal failure at 1.0."""
    tables = test_tables()
    lines = ["| planner | adversarial, d 0.5 | adversarial, d 0.75 | adversarial, d 1.0 | nominal, d 1.0 |",
             "|---|---:|---:|---:|---:|"]
    for name in TEST_ROWS:
        cells = []
        for difficulty in TEST_FILES:
            table = tables[difficulty].get(name)
            cells.append(pct(**_failure(table["adversarial"])) if table else "–")
        table = tables["1.0"].get(name)
        cells.append(pct(**_failure(table["scenarios"]["nominal"])) if table else "–")
        if any(c != "–" for c in cells):
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _failure(group: dict) -> dict:
    return {"rate": group["failure"]["rate"], "ci": group["failure"]["ci"]}


def bite_block() -> str:
    summary = json.loads((SHIPPED / "scenario_bite.json").read_text())["summary"]
    lines = ["| scenario | constant velocity fails | idm-planner fails | privileged expert fails |",
             "|---|---:|---:|---:|"]
    for scenario, row in summary.items():
        cells = [pct(row[d]["failure_rate"], row[d]["failure_ci95"]) for d in ("constant-velocity", "idm-planner",
                                                                              "expert")]
        lines.append(f"| {scenario} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: the adaptive attack-success rows, in this order (experiments/shipped_results/results/mined/<name>_b8.json, focalad-rl mine)
ASR_ROWS = ("focalad-highway", "sparsedrive-highway", "focalad-highway-ppo", "sb3-discrete", "sb3-trajectory",
            "constant-velocity", "idm-planner", "expert", "lookahead-expert")


def asr_block() -> str:
    lines = ["| policy | attack success at B = 8 |", "|---|---:|"]
    for name in ASR_ROWS:
        pooled = json.loads((SHIPPED / "mined" / f"{name}_b8.json").read_text())["asr"]["pooled"]
        low, high = pooled["ci95"]
        note = " (its own certificate)" if name == "lookahead-expert" else ""
        lines.append(f"| {name} | {100 * pooled['rate']:.0f}% [{100 * low:.0f}, {100 * high:.0f}]{note} |")
    return "\n".join(lines)


def ablation_block() -> str:
    """FocalAD vs the no-ELAI baseline per training seed (experiments/planner_ablation/planner_ablation_d0.5.json)."""
    path = EXPERIMENTS / "planner_ablation" / "planner_ablation_d0.5.json"
    policies = json.loads(path.read_text())["closed_loop"]["policies"]
    lines = ["| training seed | FocalAD adversarial | no-ELAI adversarial | FocalAD nominal | no-ELAI nominal |",
             "|---|---:|---:|---:|---:|"]
    for seed in range(3):
        cells = []
        for group in ("adversarial", "nominal"):
            for model in ("focalad", "noelai"):
                table = policies[f"{model}-s{seed}"]["table"]
                rate = table["adversarial"] if group == "adversarial" else table["scenarios"]["nominal"]
                cells.append(pct(rate["failure"]["rate"], rate["failure"]["ci"]))
        lines.append(f"| {seed} | {cells[0]} | {cells[1]} | {cells[2]} | {cells[3]} |")
    return "\n".join(lines)


def leader_block() -> str:
    """Does the plan respond to its leader (experiments/leader_sensitivity/leader_sensitivity.jsonl)."""
    path = EXPERIMENTS / "leader_sensitivity" / "leader_sensitivity.jsonl"
    rows = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
    lines = ["| checkpoint | plan shortening, leader 40 → 10 m (m) | expert's labels (m) | ELAI recall of the leader |",
             "|---|---:|---:|---:|"]
    for row in rows:
        name = row["checkpoint"] + (" (before issue #13)" if "revision" in row else "")
        recall = f"{100 * row['leader_recall']:.0f}%" if row.get("use_elai", True) else "– (no ELAI)"
        lines.append(f"| {name} | {row['model_shortening_m']:.2f} | {row['expert_shortening_m']:.2f} | {recall} |")
    return "\n".join(lines)


BLOCKS = {"test-block": test_block, "closed-loop": closed_loop_block, "bite": bite_block, "asr": asr_block, "ablation": ablation_block,
          "leader": leader_block}
#: the page → the blocks it holds (the README's sentences around its table: tests/test_readme_results.py)
PAGES = {SUMMARY: tuple(BLOCKS), README: ("test-block",)}


def block_pattern(name: str) -> re.Pattern:
    return re.compile(rf"<!-- results:{name} -->.*?<!-- /results:{name} -->", re.DOTALL)


def marked(name: str, block: str) -> str:
    return f"<!-- results:{name} -->\n{block}\n<!-- /results:{name} -->"


FIGURE = RESULTS / "failure_by_planner.png"


def failure_figure(path: Path = FIGURE) -> Path:
    """Adversarial failure (pooled, 95% Wilson interval) per planner at difficulty 0.5, 0.75 and 1.0 on the test
    block (docs/results/test_d*.json.gz), as a small PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tables = test_tables()
    names = [n for n in TEST_ROWS if all(n in t for t in tables.values())]
    fig, ax = plt.subplots(figsize=(7.5, 3.0), dpi=100)
    width = 0.27
    for k, (difficulty, table) in enumerate(tables.items()):
        rates, low, high = [], [], []
        for name in names:
            row = table[name]["adversarial"]["failure"]
            rates.append(100 * row["rate"])
            low.append(100 * (row["rate"] - row["ci"][0]))
            high.append(100 * (row["ci"][1] - row["rate"]))
        xs = [i + (k - 1) * width for i in range(len(names))]
        ax.bar(xs, rates, width, yerr=[low, high], capsize=2, label=f"difficulty {difficulty}")
    ax.set_xticks(range(len(names)), names, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("adversarial failure (%)")
    ax.set_title("Test block, 500 adversarial episodes per planner and difficulty, 95% Wilson intervals", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, metadata={"Software": None})  # no version stamp: the file changes only with the numbers
    plt.close(fig)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="replace the blocks in docs/results/summary.md")
    parser.add_argument("--figure", action="store_true", help=f"write {FIGURE.relative_to(ROOT)}")
    args = parser.parse_args()
    if args.figure:
        print(failure_figure())
        return
    if not args.write:
        for name, make in BLOCKS.items():
            print(marked(name, make()) + "\n")
        return
    for page, names in PAGES.items():
        text = page.read_text()
        for name in names:
            block = marked(name, BLOCKS[name]())
            text, count = block_pattern(name).subn(lambda m, b=block: b, text)
            if count != 1:
                raise SystemExit(f"{page.relative_to(ROOT)}: expected one '<!-- results:{name} -->' block, "
                                 f"found {count}")
        page.write_text(text)


if __name__ == "__main__":
    main()
