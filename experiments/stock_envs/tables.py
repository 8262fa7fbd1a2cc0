"""The tables of docs/stock_envs.md from the committed closed-loop outputs of this study.

    .venv/bin/python experiments/stock_envs/tables.py > experiments/stock_envs/results/tables.md
    .venv/bin/python experiments/stock_envs/tables.py --write   # also into docs/stock_envs.md, between its markers

Reads results/zero_shot_<id>.json.gz (zero_shot.sh) and, where present, results/anchors_<id>_<budget>.json.gz
(evaluate.sh, one file per frame budget; the shipped planner's row is in each, identical). Per stock id and policy: episodes, crash rate (collision) and failure rate (collision, off-road or
any non-time-limit ending other than merge-v0's end of road) with 95 % Wilson intervals, mean speed (m/s),
distance driven (m), lane changes per minute, highway-env's own episode reward (its step rewards summed), and our
reward where the policy drives our adapter. The stock return is put on the stock 1 Hz cadence (the episode's mean
step reward times the seconds driven): our planners decide at 2 Hz, and summing twice the decisions would double it. Rows of several seeds (``<group>-s<seed>``) are pooled per group, with
the per-seed crash rates beside.

Comparisons, each family Holm-corrected (focalad_rl/metrics/multiple_comparisons.py):
* fine-tuned vs each SB3 anchor group at the same frames: Fisher's exact test on the pooled crash counts (the SB3
  agents play the stock env natively, our planners the adapter: the same seeds, not the same episodes, so unpaired);
* fine-tuned vs the shipped planner (before → after, both in the adapter on the same seeds): exact McNemar test
  over (seed, episode) pairs of crash outcomes.
"""

from __future__ import annotations

import math
import re
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from focalad_rl.metrics.intervals import wilson_interval
from focalad_rl.metrics.multiple_comparisons import holm
from focalad_rl.report.findings import exact_binomial_p
from focalad_rl.runs import read_json

RESULTS = Path(__file__).resolve().parent / "results"
IDS = ("highway-v0", "highway-fast-v0", "merge-v0")
SEEDED = re.compile(r"^(?P<group>.+)-s(?P<seed>\d+)$")


def fisher_exact_p(a: int, n1: int, c: int, n2: int) -> float:
    """Two-sided Fisher exact p of a/n1 vs c/n2 (sum of the tables no more likely than the observed one)."""
    total, k = n1 + n2, a + c

    def prob(x: int) -> float:
        return math.comb(n1, x) * math.comb(n2, k - x) / math.comb(total, k)

    observed = prob(a)
    return min(1.0, sum(prob(x) for x in range(max(0, k - n2), min(k, n1) + 1) if prob(x) <= observed * (1 + 1e-9)))


def summary(records: list[dict]) -> dict:
    """Pooled numbers of a list of closed-loop records."""
    n = len(records)
    crashes = sum(bool(r["collided"]) for r in records)
    failures = sum(bool(r["failure"]) for r in records)
    minutes = sum(r["extra"]["time_s"] for r in records) / 60.0
    # highway-env's reward is a per-decision rate: our planners decide at 2 Hz, the SB3 agents at the stock 1 Hz, so
    # the episode sum is put on the stock cadence (mean per decision x seconds driven, 1 decision per s)
    stock = [r["stock_reward"] / r["extra"]["steps"] * r["extra"]["time_s"] for r in records
             if r.get("stock_reward") is not None and r["extra"]["steps"]]
    ours = [r["reward"] for r in records if r.get("reward") is not None]
    return {"n": n, "crashes": crashes, "failures": failures,
            "crash": crashes / n, "crash_ci": wilson_interval(crashes, n),
            "failure": failures / n, "failure_ci": wilson_interval(failures, n),
            "speed": sum(r["mean_speed"] for r in records) / n,
            "distance": sum(r["progress_m"] for r in records) / n,
            "lane_changes_per_min": sum(r["extra"].get("lane_changes", 0) for r in records) / minutes,
            "stock_reward": sum(stock) / len(stock) if stock else None,
            "reward": sum(ours) / len(ours) if ours else None}


def groups(policies: dict) -> dict[str, dict[int | None, list[dict]]]:
    """Row name → {seed or None: records}: ``<group>-s<seed>`` rows pooled under ``<group>``."""
    out: dict[str, dict] = defaultdict(dict)
    for name, entry in policies.items():
        match = SEEDED.match(name)
        group, seed = (match["group"], int(match["seed"])) if match else (name, None)
        out[group][seed] = entry["records"]
    return out


def pct(x: float) -> str:
    return f"{100 * x:.1f}"


def row(name: str, by_seed: dict, s: dict) -> str:
    seeds = sorted(k for k in by_seed if k is not None)
    spread = " / ".join(pct(summary(by_seed[k])["crash"]) for k in seeds) if len(seeds) > 1 else ""
    lo, hi = s["crash_ci"]
    flo, fhi = s["failure_ci"]
    stock = f"{s['stock_reward']:.1f}" if s["stock_reward"] is not None else "–"
    ours = f"{s['reward']:.1f}" if s["reward"] is not None else "–"
    return (f"| {name} | {s['n']} | {pct(s['crash'])} [{pct(lo)}, {pct(hi)}] | {spread or '–'} | "
            f"{pct(s['failure'])} [{pct(flo)}, {pct(fhi)}] | {s['speed']:.1f} | {s['distance']:.0f} | "
            f"{s['lane_changes_per_min']:.2f} | {stock} | {ours} |")


HEADER = ("| policy | episodes | crash % [95% CI] | per seed | failure % [95% CI] | speed (m/s) | distance (m) | "
          "lane changes / min | stock return (1 Hz) | our reward |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")


def _played(records: list[dict]) -> list[dict]:
    """The records without their wall-clock seconds (what a replay may change)."""
    return [{**r, "extra": {k: v for k, v in r["extra"].items() if k != "wall_s"}} for r in records]


def table(paths: list[Path], title: str) -> tuple[str, dict]:
    """One stock id's table from its files (the same seeds and episode length: checked); a row in several files
    (the shipped planner, replayed beside each budget's runs and in the zero-shot run, on later commits) must be the
    same in each, wall-clock seconds aside, and is shown once."""
    policies: dict[str, dict] = {}
    protocols = []
    for path in paths:
        closed = read_json(path)["closed_loop"]
        protocols.append(closed["protocol"])
        for name, entry in closed["policies"].items():
            if name in policies and _played(policies[name]["records"]) != _played(entry["records"]):
                raise SystemExit(f"{path}: row {name} differs from the same row of another file")
            policies[name] = entry
    p = protocols[0]
    if any((q["seeds"], q["duration"]) != (p["seeds"], p["duration"]) for q in protocols):
        raise SystemExit(f"{title}: the files played different seeds or episode lengths")
    grouped = groups(policies)
    seeds = next(iter(p["seeds"].values()))
    sources = ", ".join(f"`{path.relative_to(ROOT)}`" for path in paths)
    lines = [f"### {title}", "", (f"{p['episodes_per_scenario']} episodes, seeds {seeds[0]}…{seeds[-1]}, "
             f"{p['duration']:.0f} s; from {sources}"), "", HEADER]
    for name, by_seed in grouped.items():
        pooled = [r for k in sorted(by_seed, key=lambda k: (k is None, k or 0)) for r in by_seed[k]]
        lines.append(row(name, by_seed, summary(pooled)))
    return "\n".join(lines), grouped


def comparisons(stock: str, grouped: dict) -> list[str]:
    """Fine-tuned vs the anchors at equal frames (Fisher) and vs the shipped planner (McNemar), Holm each."""
    out = []
    anchors = [(g, int(g.rsplit("-", 1)[1])) for g in grouped if g.startswith("sb3-")]
    finetuned = [(g, int(g.rsplit("-", 1)[1])) for g in grouped if g.startswith("finetuned-")]
    tests = []
    for group, frames in finetuned:
        a = summary([r for rs in grouped[group].values() for r in rs])
        for anchor, f in anchors:
            if f != frames:
                continue
            b = summary([r for rs in grouped[anchor].values() for r in rs])
            tests.append((f"{group} vs {anchor}", a, b, fisher_exact_p(a["crashes"], a["n"], b["crashes"], b["n"])))
    if tests:
        adjusted, reject = holm([t[3] for t in tests])
        out += [(f"**{stock}: fine-tuned vs the SB3 anchors at equal frames** (crash; Fisher exact, Holm over "
                f"{len(tests)})"), "", "| comparison | crash % | crash % | p | Holm p | significant |",
                "|---|---:|---:|---:|---:|---|"]
        out += [f"| {name} | {pct(a['crash'])} | {pct(b['crash'])} | {p:.3g} | {q:.3g} | {'yes' if r else 'no'} |"
                for (name, a, b, p), q, r in zip(tests, adjusted, reject, strict=True)]
        out.append("")
    paired = []
    for group, _ in finetuned:
        # before: the checkpoint the recipe starts from (the end-to-end recipe: the pretrained planner)
        start = "focalad-highway" if group.startswith("finetuned-e2e-") else "focalad-highway-ppo"
        shipped = grouped.get(start, {}).get(None)
        if shipped is None:
            continue
        before = {r["seed"]: bool(r["collided"]) for r in shipped}
        fixed = broken = 0
        for records in grouped[group].values():
            for r in records:
                fixed += before[r["seed"]] and not r["collided"]
                broken += (not before[r["seed"]]) and bool(r["collided"])
        paired.append((f"{start} → {group}", fixed, broken, exact_binomial_p(fixed, broken)))
    if paired:
        adjusted, reject = holm([t[3] for t in paired])
        out += [(f"**{stock}: before → after fine-tuning** (the checkpoint a recipe starts from vs its fine-tuned seeds, "
                f"pooled, on the same episodes; crash; exact McNemar, Holm over {len(paired)})"), "",
                "| before → after | crashes fixed | crashes new | p | Holm p | significant |", "|---|---:|---:|---:|---:|---|"]
        out += [f"| {g} | {f} | {b} | {p:.3g} | {q:.3g} | {'yes' if r else 'no'} |"
                for (g, f, b, p), q, r in zip(paired, adjusted, reject, strict=True)]
        out.append("")
    return out


DOC = ROOT / "docs" / "stock_envs.md"
TITLE = "## Per stock id: zero-shot, the SB3 anchors, and our planner fine-tuned in highway-fast-v0"
START, END = "<!-- stock tables: start (experiments/stock_envs/tables.py --write) -->", "<!-- stock tables: end -->"


def render() -> str:
    """Every table, as markdown: per stock id, every policy played on its test seeds (the zero-shot run and the
    runs of each frame budget), then the comparisons."""
    parts = [TITLE, ""]
    for stock in IDS:
        paths = [*sorted(RESULTS.glob(f"anchors_{stock}_*.json.gz")), RESULTS / f"zero_shot_{stock}.json.gz"]
        paths = [p for p in paths if p.is_file()]
        if paths:
            text, grouped = table(paths, stock)
            parts += [text, "", *comparisons(stock, grouped)]
    return "\n".join(parts).rstrip() + "\n"


def doc_section(text: str) -> str:
    """The tables as docs/stock_envs.md holds them (its headings one level down)."""
    return text.replace("\n### ", "\n#### ").replace(TITLE, "#" + TITLE, 1)


def write_doc(text: str, path: Path = DOC) -> None:
    doc = path.read_text()
    if START not in doc or END not in doc:
        raise SystemExit(f"{path}: the markers {START!r} and {END!r} are missing")
    head, rest = doc.split(START, 1)
    _, tail = rest.split(END, 1)
    path.write_text(f"{head}{START}\n\n{doc_section(text)}\n{END}{tail}")


def main() -> None:
    text = render()
    if "--write" in sys.argv[1:]:
        write_doc(text)
    print(text, end="")


if __name__ == "__main__":
    main()
