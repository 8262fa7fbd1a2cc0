"""The report's content as a list of sections, built from the ``metrics.json`` dict alone.

``report.md`` and ``index.html`` are two renderings of this one document, so they can never disagree with each
other or with metrics.json: every number printed here is formatted from a value read out of that dict.

A section is ``{"title": str, "blocks": [block, ...]}``; a block is one of

* ``{"type": "paragraph", "text": str}``; ``{"type": "lead", "text": str}`` (the headline sentence, emphasised)
* ``{"type": "list", "items": [str, ...]}``
* ``{"type": "findings", "items": [finding, ...]}`` (:mod:`focalad_rl.report.findings` dicts)
* ``{"type": "table", "title": str, "markdown": str, "note": str}`` (a pipe table; ``note`` printed below it)
* ``{"type": "image", "path": str (relative to the report dir), "caption": str}``; ``"animation"``: the same
  keys, an animated GIF (laid out at its natural size, several side by side where they fit)
"""

from __future__ import annotations

import json
import math
from typing import Any

from focalad_rl.envs.registry import LABELS
from focalad_rl.metrics.table import format_closed_loop_table, format_motion_table, format_planning_table
from focalad_rl.report.curves import missing_curves, plotted_curves
from focalad_rl.report.figures import empty_panel
from focalad_rl.report.findings import OPEN_LOOP_THRESHOLDS, SCORE_TIE, SIGNIFICANCE
from focalad_rl.report.overlay import LEGEND
from focalad_rl.report.qualitative import KINDS

CONVENTIONS = {"stp3": "ST-P3 / VAD / SparseDrive and the FocalAD paper: the value at T averages the steps "
                       "up to T",
               "uniad": "UniAD: the value at T is the value of the step at T"}
#: what each scenario tests (the multi-ability table's column names): each scenario file's label
ABILITIES = LABELS


def build_document(m: dict[str, Any]) -> list[dict[str, Any]]:
    """The report's sections for ``m`` (the metrics.json dict written by :mod:`focalad_rl.report.build`).

    Pictures first: the headline (failure rate per scenario for every policy, and what changed significantly),
    the replayed episodes, then the findings, training curves, the tables and how it was made.
    """
    sections = []
    if m.get("closed_loop"):
        sections.append(_headline(m))
        sections.append(_qualitative(m))
    sections.append(_findings(m))
    if m.get("training"):
        sections.append(_training(m))
    if m.get("closed_loop"):
        sections.append(_closed_loop(m))
    if m.get("open_loop"):
        sections.append(_open_loop(m))
    sections.append(_summary(m))
    sections.append({"title": "Reproduce", "blocks": [
        {"type": "paragraph", "text": "Command: " + m["command"]},
        {"type": "paragraph", "text": f"Evaluation cache: {_cache_text(m['cache'])}."}]})
    return sections


def _headline(m: dict[str, Any]) -> dict[str, Any]:
    p = m["closed_loop"]["protocol"]
    blocks = [{"type": "lead", "text": m["headline"]}] if m.get("headline") else []
    if m["figures"].get("headline"):
        blocks.append({"type": "image", "path": m["figures"]["headline"], "caption": (
            f"Failure rate per scenario (any ending but the {p['duration']} s time limit: collision, leaving the "
            f"road, another termination) on the same {p['episodes_per_scenario']} held-out episodes per scenario "
            f"for every policy, difficulty {p['difficulty']}; whiskers: 95% Wilson intervals; * over after: its "
            "change from before is significant (exact McNemar on the paired episodes, p < 0.05). References are "
            "drawn lighter.")})
    return {"title": "Headline", "blocks": blocks}


def _summary(m: dict[str, Any]) -> dict[str, Any]:
    items = []
    for name in m["order"]:
        p = m["policies"][name]
        sha = p.get("fingerprint", {}).get("weights_sha256") or p.get("fingerprint", {}).get("zip_sha256")
        items.append(f"{name} ({p['role']}, {p['kind']}): {p['source']}" + (f", weights sha256 {sha[:12]}"
                                                                             if sha else ""))
    blocks = [{"type": "paragraph", "text": "Policies compared:"}, {"type": "list", "items": items}]
    if m.get("closed_loop"):
        p = m["closed_loop"]["protocol"]
        seeds = next(iter(p["seeds"].values()))
        blocks.append({"type": "paragraph", "text": (
            f"Closed loop: {p['episodes_per_scenario']} held-out episodes per scenario (seeds {seeds[0]} to "
            f"{seeds[-1]}), the same episodes for every policy, in {', '.join(p['scenarios'])}; difficulty "
            f"{p['difficulty']}, {p['duration']} s per episode; route = {p['route']}"
            + (f"; env {json.dumps(p['env'], sort_keys=True)}" if p.get("env") else "") + ".")})
    if m.get("data"):
        d = m["data"]
        blocks.append({"type": "paragraph", "text": (
            f"Open loop: dataset {d['root']} (manifest sha256 {d['manifest_sha256'][:12]}), splits "
            f"{', '.join(d['splits'])}.")})
    else:
        blocks.append({"type": "paragraph", "text": "Open loop: not evaluated (no --data given)."})
    return {"title": "What was compared", "blocks": blocks}


def _findings(m: dict[str, Any]) -> dict[str, Any]:
    findings = m["findings"]
    regressions = [f for f in findings if f["change"] == "regression"]
    improvements = [f for f in findings if f["change"] == "improvement"]
    head = (f"{len(improvements)} significant improvement(s), {len(regressions)} significant regression(s) "
            "(flagged); everything else shows no significant change.")
    thresholds = ", ".join(f"{name} {100 * t.relative:g}% relative"
                           + (f" and {100 * t.absolute:g} pp absolute" if t.absolute else "")
                           for name, t in OPEN_LOOP_THRESHOLDS.items())
    rule = (f"A change is called an improvement or a regression only when it is significant. Closed-loop rates: "
            f"exact McNemar test on the episodes both policies drove (paired by scenario and seed), p < "
            f"{SIGNIFICANCE:g}; the driving score: exact sign test on the same pairs (changes under "
            f"{100 * SCORE_TIE:g} pp are ties). {_family(findings)}Open-loop metrics: beyond "
            "the seed spread when several training seeds are given, otherwise beyond a practical threshold "
            f"({thresholds}; about one to two training-seed standard deviations of the pretraining recipes). Rates "
            "carry 95% Wilson intervals; pp = percentage points.")
    seeds = [n for n in m["order"] if m["policies"][n]["role"] == "after-seed"]
    if seeds:
        rule += (f" Open loop here compares before with after and {len(seeds)} more training seed(s) of it "
                 f"({', '.join(seeds)}).")
    blocks = [{"type": "paragraph", "text": f"before = {m['policies']['before']['source']}, after = "
                                            f"{m['policies']['after']['source']}. {head}"},
              {"type": "paragraph", "text": rule}]
    significant = [f for f in findings if f["significant"]]
    rest = [f for f in findings if not f["significant"]]
    if significant:  # the few that mean something first, then the rest
        blocks += [{"type": "paragraph", "text": "Significant:"}, {"type": "findings", "items": significant}]
        if rest:
            blocks.append({"type": "paragraph", "text": "No significant change (or not comparable):"})
    if rest or not significant:
        blocks.append({"type": "findings", "items": rest})
    return {"title": "Findings: before → after", "blocks": blocks}


def _family(findings: list[dict[str, Any]]) -> str:
    """The sentence saying how many closed-loop tests were Holm-corrected together ("" when none were)."""
    sizes = {f["test"]["comparisons"] for f in findings if "comparisons" in f["test"]}
    if not sizes:
        return ""
    return (f"These closed-loop tests are one family: each p-value is Holm-corrected over {max(sizes)} "
            "comparisons, and the corrected p decides. ")


def _closed_loop(m: dict[str, Any]) -> dict[str, Any]:
    policies = m["closed_loop"]["policies"]
    names = _ordered(m, policies)
    scenarios = m["closed_loop"]["protocol"]["scenarios"]
    groups = [(s, lambda t, s=s: t["scenarios"].get(s)) for s in scenarios]
    groups += [("adversarial (pooled)", lambda t: t["adversarial"]), ("all", lambda t: t["all"])]

    def table(cell, column: str) -> str:
        lines = ["| Scenario | n | " + " | ".join(f"{n} {column}" for n in names) + " |",
                 "|" + "|".join(["---"] + ["---:"] * (len(names) + 1)) + "|"]
        for label, pick in groups:
            entries = [pick(policies[n]["table"]) for n in names]
            if not entries[0] or not entries[0]["n"]:
                continue
            lines.append(f"| {label} | {entries[0]['n']} | " + " | ".join(cell(e) for e in entries) + " |")
        return "\n".join(lines)

    blocks = [
        {"type": "table", "title": "Failure rate per scenario (same episodes for every policy)",
         "markdown": table(lambda e: rate_cell(e["failure"]), "failure (%) [95% CI]"),
         "note": "Failure = any ending but the time limit (collision, off-road, another termination)."},
        {"type": "table", "title": "Its parts: collision and off-road rate per scenario",
         "markdown": table(lambda e: f"{percent(e['collision']['rate'])} / {percent(e['off_road']['rate'])}",
                           "collision / off-road (%)"),
         "note": "Per-policy tables below give their 95% intervals."}]
    adversarial = [s for s in scenarios if s != "nominal"]
    if adversarial:
        header = ("| Policy | " + " | ".join(f"{ABILITIES.get(s, s)} ({s})" for s in adversarial)
                  + " | Mean ability |")
        lines = [header, "|" + "|".join(["---"] + ["---:"] * (len(adversarial) + 1)) + "|"]
        for n in names:
            abilities = policies[n]["table"]["abilities"]
            lines.append(f"| {n} | " + " | ".join(percent(abilities.get(s)) for s in adversarial)
                         + f" | {percent(abilities.get('mean'))} |")
        blocks.append({"type": "table", "title": "Multi-ability: success rate (%) per adversarial scenario",
                       "markdown": "\n".join(lines), "note": "Success = no failure: the episode ran to its time "
                       "limit without a collision or leaving the road (Bench2Drive-style ability)."})
    if m["figures"].get("increase_rate"):
        blocks.append({"type": "image", "path": m["figures"]["increase_rate"], "caption": (
            "Fig. IncreaseRate for our policies: nominal vs adversarial failure rate (bars) and the "
            "increase factor adversarial / nominal (line).")})
    blocks += [{"type": "paragraph", "text": line} for line in _empty_increase_panels(m)]
    for n in names:
        text = format_closed_loop_table(policies[n]["table"])
        body, _, footer = text.partition("\n\n")
        blocks.append({"type": "table", "title": f"{n}: closed loop per scenario", "markdown": body,
                       "note": footer})
    return {"title": "Closed loop", "blocks": blocks}


def _empty_increase_panels(m: dict[str, Any]) -> list[str]:
    """A sentence for each IncreaseRate panel left out because every value in it is zero."""
    lines = []
    for panel, rows in m.get("increase_rate", {}).items():
        if rows and empty_panel(rows):
            what = ("the failure rate" if panel == "closed_loop" else
                    "open-loop planning collision (stp3 avg)")
            lines.append(f"No {panel.replace('_', '-')} IncreaseRate panel: {what} is 0 on both the nominal and "
                         f"the adversarial side for every policy ({', '.join(rows)}), so there is nothing to "
                         "compare.")
    return lines


def _open_loop(m: dict[str, Any]) -> dict[str, Any]:
    results = m["open_loop"]
    splits = m["data"]["splits"]
    blocks = []
    for split in splits:
        rows = {n: results[n][split] for n in _ordered(m, results) if split in results[n]}
        samples = int(next(iter(rows.values()))["samples"])
        for convention, meaning in CONVENTIONS.items():
            planning = {n: _strip(r, f"planning.{convention}.") for n, r in rows.items()}
            # an all-zero collision block says nothing: leave its columns out and say so in one line
            collided = any(v for r in planning.values() for k, v in r.items() if k.startswith("collision_"))
            table = format_planning_table(planning, convention=convention, collision=collided)
            note = f"{convention}: {meaning}."
            if not collided:
                note += (" Planning collision is 0 at every horizon for every policy on this split, so its "
                         "columns are left out.")
            blocks.append({"type": "table", "title": f"Planning on {split} ({samples} samples), convention "
                                                     f"{convention}", "markdown": table, "note": note})
        blocks.append({"type": "table", "title": f"Motion on {split}",
                       "markdown": format_motion_table({n: _strip(r, "motion.") for n, r in rows.items()}),
                       "note": "Top-k recall of critical agents: " + "; ".join(
                           f"{n} {_number(r['topk_recall'], 3)}" for n, r in rows.items()) + "."})
    return {"title": "Open loop", "blocks": blocks}


def _training(m: dict[str, Any]) -> dict[str, Any]:
    t = m["training"]
    panels = plotted_curves(t)
    counts = {len(t["curves"][name]) for name, _ in panels}
    text = (f"Fine-tuning run {t['run']} (read from its {t['source']} logs): one point per collected batch"
            + (f", {max(counts)} batches." if counts else "."))
    blocks = [{"type": "paragraph", "text": text}]
    if m["figures"].get("training_curves"):
        blocks.append({"type": "image", "path": m["figures"]["training_curves"], "caption": (
            "Per-batch values against frames: " + ", ".join(label for _, label in panels)
            + ". Rates and returns are over the episodes that ended in each batch; grey band: critic warm-up "
              "(the policy is not updated); dashed: the curriculum's adversarial share.")})
    missing = missing_curves(t)
    if missing:
        blocks.append({"type": "paragraph", "text": "Not drawn, no finite value logged: " + "; ".join(missing)
                       + "."})
    return {"title": "Training curves", "blocks": blocks}


def _qualitative(m: dict[str, Any]) -> dict[str, Any]:
    cases = m.get("qualitative", [])
    note = m.get("qualitative_note")
    blocks = [{"type": "paragraph", "text": note}] if note else []
    if not cases:
        blocks.append({"type": "paragraph", "text": "No episode to show."})
    for case in cases:
        labels = _ordered(m, case["replay_failed"])
        replay = ", ".join(f"{k}: {case['replay_endings'][k]}" for k in labels)
        text = (f"{case['scenario']}, seed {case['seed']}: {KINDS[case['kind']]} (replay endings: {replay}"
                + ("" if case["replay_matches"] else "; the replay does NOT match the evaluation") + ").")
        blocks.append({"type": "paragraph", "text": text})
        width, height = case["frame_size"]
        if "animation" in case["files"]:
            blocks.append({"type": "animation", "path": case["files"]["animation"], "caption": (
                f"{' | '.join(labels)} side by side on the same episode, one frame per decision (0.5 s), "
                f"{width}×{height} px; the road runs up, ego-centred. {LEGEND}.")})
        blocks.append({"type": "image", "path": case["files"]["strip"], "caption": (
            f"{len(labels)} policies at a few moments of the same episode, time running left to right.")})
    return {"title": "Replayed episodes: what the planner saw and did", "blocks": blocks}


def _ordered(m: dict[str, Any], present: dict[str, Any]) -> list[str]:
    """The policy names of ``present`` in the report's order (metrics.json itself stores keys sorted)."""
    return [n for n in m["order"] if n in present]


def rate_cell(entry: dict[str, Any]) -> str:
    """"24.0 [17.1, 33.2]": a rate and its interval in percent, one decimal (as the closed-loop tables)."""
    low, high = entry["ci"]
    return f"{percent(entry['rate'])} [{percent(low)}, {percent(high)}]"


def percent(value: float | None, digits: int = 1) -> str:
    return _number(None if value is None else 100 * value, digits)


def _number(value: float | None, digits: int) -> str:
    return f"{value:.{digits}f}" if value is not None and math.isfinite(value) else "–"


def _strip(metrics: dict[str, float], prefix: str) -> dict[str, float]:
    return {k[len(prefix):]: v for k, v in metrics.items() if k.startswith(prefix)}


def _cache_text(cache: dict[str, Any]) -> str:
    if not cache["enabled"]:
        return "off (--no-cache), everything was evaluated afresh"
    parts = [f"{kind}: {cache['hits'].get(kind, 0)} reused, {cache['misses'].get(kind, 0)} evaluated"
             for kind in sorted(set(cache["hits"]) | set(cache["misses"]))]
    return f"{cache['root']} ({'; '.join(parts) or 'nothing looked up'})"
