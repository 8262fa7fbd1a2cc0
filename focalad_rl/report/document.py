"""The report's content as a list of sections, built from the ``metrics.json`` dict alone.

``report.md`` and ``index.html`` are two renderings of this one document, so they can never disagree with each
other or with metrics.json: every number printed here is formatted from a value read out of that dict.

A section is ``{"title": str, "blocks": [block, ...]}``; a block is one of

* ``{"type": "paragraph", "text": str}``
* ``{"type": "list", "items": [str, ...]}``
* ``{"type": "findings", "items": [finding, ...]}`` (:mod:`focalad_rl.report.findings` dicts)
* ``{"type": "table", "title": str, "markdown": str, "note": str}`` (a pipe table; ``note`` printed below it)
* ``{"type": "image", "path": str (relative to the report dir), "caption": str}``
"""

from __future__ import annotations

import math
from typing import Any

from focalad_rl.metrics.table import format_closed_loop_table, format_motion_table, format_planning_table

CONVENTIONS = {"stp3": "ST-P3 / VAD / SparseDrive and the FocalAD paper: the value at T averages the steps "
                       "up to T",
               "uniad": "UniAD: the value at T is the value of the step at T"}
#: what each adversarial scenario tests (the multi-ability table's column names)
ABILITIES = {"cut-in": "yield to a cut-in", "sudden-brake": "emergency brake",
             "tailgate": "tailgater ahead-slowing", "blind-spot": "blind-spot lane change",
             "merge": "merge without yielding"}


def build_document(m: dict[str, Any]) -> list[dict[str, Any]]:
    """The report's sections for ``m`` (the metrics.json dict written by :mod:`focalad_rl.report.build`)."""
    sections = [_summary(m), _findings(m)]
    if m.get("closed_loop"):
        sections.append(_closed_loop(m))
    if m.get("open_loop"):
        sections.append(_open_loop(m))
    if m.get("training"):
        sections.append(_training(m))
    if m.get("closed_loop"):
        sections.append(_qualitative(m))
    sections.append({"title": "Reproduce", "blocks": [
        {"type": "paragraph", "text": "Command: " + m["command"]},
        {"type": "paragraph", "text": f"Evaluation cache: {_cache_text(m['cache'])}."}]})
    return sections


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
            f"{p['difficulty']}, {p['duration']} s per episode; route = {p['route']}.")})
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
    head = (f"{len(regressions)} regression(s) flagged below." if regressions else
            "No metric got worse from before to after.")
    return {"title": "Findings: before → after", "blocks": [
        {"type": "paragraph", "text": f"before = {m['policies']['before']['source']}, after = "
                                      f"{m['policies']['after']['source']}. {head} Rates carry 95% Wilson "
                                      "intervals; pp = percentage points."},
        {"type": "findings", "items": findings}]}


def _closed_loop(m: dict[str, Any]) -> dict[str, Any]:
    policies = m["closed_loop"]["policies"]
    names = _ordered(m, policies)
    scenarios = m["closed_loop"]["protocol"]["scenarios"]
    header = "| Scenario | n | " + " | ".join(f"{n} collision (%) [95% CI]" for n in names) + " |"
    lines = [header, "|" + "|".join(["---"] + ["---:"] * (len(names) + 1)) + "|"]
    groups = [(s, lambda t, s=s: t["scenarios"].get(s)) for s in scenarios]
    groups += [("adversarial (pooled)", lambda t: t["adversarial"]), ("all", lambda t: t["all"])]
    for label, pick in groups:
        entries = [pick(policies[n]["table"]) for n in names]
        if not entries[0] or not entries[0]["n"]:
            continue
        cells = " | ".join(rate_cell(e["collision"]) for e in entries)
        lines.append(f"| {label} | {entries[0]['n']} | {cells} |")
    blocks = [{"type": "table", "title": "Collision rate per scenario (same episodes for every policy)",
               "markdown": "\n".join(lines), "note": ""}]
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
                       "markdown": "\n".join(lines), "note": "Success = the episode ran to its end without a "
                       "collision or leaving the road (Bench2Drive-style ability)."})
    if m["figures"].get("increase_rate"):
        blocks.append({"type": "image", "path": m["figures"]["increase_rate"], "caption": (
            "Fig. IncreaseRate for our policies: nominal vs adversarial collision rate (bars) and the "
            "increase factor adversarial / nominal (line).")})
    for n in names:
        table = format_closed_loop_table(policies[n]["table"])
        body, _, footer = table.partition("\n\n")
        blocks.append({"type": "table", "title": f"{n}: closed loop per scenario", "markdown": body,
                       "note": footer})
    return {"title": "Closed loop", "blocks": blocks}


def _open_loop(m: dict[str, Any]) -> dict[str, Any]:
    results = m["open_loop"]
    splits = m["data"]["splits"]
    blocks = []
    for split in splits:
        rows = {n: results[n][split] for n in _ordered(m, results) if split in results[n]}
        samples = int(next(iter(rows.values()))["samples"])
        for convention, meaning in CONVENTIONS.items():
            table = format_planning_table({n: _strip(r, f"planning.{convention}.") for n, r in rows.items()},
                                          convention=convention)
            blocks.append({"type": "table", "title": f"Planning on {split} ({samples} samples), convention "
                                                     f"{convention}", "markdown": table,
                           "note": f"{convention}: {meaning}."})
        blocks.append({"type": "table", "title": f"Motion on {split}",
                       "markdown": format_motion_table({n: _strip(r, "motion.") for n, r in rows.items()}),
                       "note": "Top-k recall of critical agents: " + "; ".join(
                           f"{n} {_number(r['topk_recall'], 3)}" for n, r in rows.items()) + "."})
    return {"title": "Open loop", "blocks": blocks}


def _training(m: dict[str, Any]) -> dict[str, Any]:
    t = m["training"]
    text = f"Fine-tuning run {t['run']} (read from its {t['source']} logs)."
    blocks = [{"type": "paragraph", "text": text}]
    if m["figures"].get("training_curves"):
        blocks.append({"type": "image", "path": m["figures"]["training_curves"],
                       "caption": "Episode return, collision rate of the episodes that ended in each batch, "
                                  "and KL to the imitation prior, against frames."})
    return {"title": "Training curves", "blocks": blocks}


def _qualitative(m: dict[str, Any]) -> dict[str, Any]:
    from focalad_rl.report.qualitative import KINDS

    cases = m.get("qualitative", [])
    note = m.get("qualitative_note")
    blocks = [{"type": "paragraph", "text": note}] if note else []
    if not cases:
        blocks.append({"type": "paragraph", "text": "No episode to show."})
    for case in cases:
        labels = _ordered(m, case["replay_collided"])
        replay = ", ".join(f"{k} {'collided' if case['replay_collided'][k] else 'did not collide'}"
                           for k in labels)
        text = (f"{case['scenario']}, seed {case['seed']}: {KINDS[case['kind']]} (replay: {replay}"
                + ("" if case["replay_matches"] else "; the replay does NOT match the evaluation") + ").")
        blocks.append({"type": "paragraph", "text": text})
        blocks.append({"type": "image", "path": case["files"]["strip"], "caption": (
            "Columns: " + " | ".join(labels) + "; time runs down. Blue: ego plan; purple: each agent's "
            "most likely predicted motion; amber: ELAI's top-k links, labelled and sized by α.")})
        for label in labels:
            if f"{label}_gif" in case["files"]:
                blocks.append({"type": "image", "path": case["files"][f"{label}_gif"],
                               "caption": f"{label}, one frame per decision (0.5 s)."})
    return {"title": "Qualitative evidence", "blocks": blocks}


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
