"""Findings: each before-vs-after comparison as one plain sentence with its delta and interval.

A finding is a JSON-able dict (it is stored in metrics.json and the report prints its ``text`` verbatim)::

    {"id": "closed_loop.adversarial.collision", "section": "closed loop",
     "subject": "Adversarial collision rate", "unit": "%" | "m" | "x", "better": "lower" | "higher",
     "before": 0.24, "after": 0.12, "before_ci": [0.17, 0.33] | None, "after_ci": [...] | None,
     "delta": -0.12, "relative": -0.5 | None,
     "change": "improvement" | "regression" | "unchanged" | "undefined",
     "paired": {"episodes", "fixed", "newly_collide", "p_value"} | None,   # collision findings given records
     "conclusive": True | False | None,
     "text": "Adversarial collision rate fell from 24% [17, 33] to 12% [7, 20] (−12 pp, −50%); paired over
     100 episodes: 14 no longer collide, 2 newly collide, exact McNemar p = 0.0042."}

Values are fractions for rates (printed in percent), metres for L2 / minADE, a plain ratio for the increase
factor. ``conclusive``: for collision rates with paired episodes, McNemar's exact test on the episodes that
changed outcome (p < 0.05); otherwise false when the two 95 % Wilson intervals overlap (the sentence says so;
overlap is a conservative reading, not a test); ``None`` when the metric has no interval (open loop, means). A
regression's text starts with "Regression:".
"""

from __future__ import annotations

import math
from typing import Any

MINUS = "\u2212"  # a real minus sign: "−50%" reads better than "-50%"


def closed_loop_findings(before: dict[str, Any], after: dict[str, Any],
                         before_records: list[dict[str, Any]] | None = None,
                         after_records: list[dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """Findings from two :func:`focalad_rl.metrics.closed_loop_table` dicts played on the same episodes.

    With the episode records as well, each collision finding also gets ``paired`` (:func:`paired_collisions`
    over its episodes) and is ``conclusive`` when the exact McNemar test gives p < 0.05.
    """
    def paired(keep) -> dict[str, Any] | None:
        if before_records is None or after_records is None:
            return None
        return paired_collisions([r for r in before_records if keep(r["scenario"])],
                                 [r for r in after_records if keep(r["scenario"])])

    out = []
    if before["adversarial"]["n"]:
        out.append(_rate_finding("closed_loop.adversarial.collision", "Adversarial collision rate",
                                 before["adversarial"]["collision"], after["adversarial"]["collision"],
                                 "lower", paired(lambda s: s != "nominal")))
    if "nominal" in before["scenarios"]:
        out.append(_rate_finding("closed_loop.nominal.collision", "Nominal collision rate",
                                 before["scenarios"]["nominal"]["collision"],
                                 after["scenarios"]["nominal"]["collision"], "lower",
                                 paired(lambda s: s == "nominal")))
    for name, entry in before["scenarios"].items():
        if name != "nominal" and name in after["scenarios"]:
            out.append(_rate_finding(f"closed_loop.{name}.collision", f"Collision rate in {name}",
                                     entry["collision"], after["scenarios"][name]["collision"], "lower",
                                     paired(lambda s, name=name: s == name)))
    if before["adversarial"]["n"]:
        out.append(_rate_finding("closed_loop.adversarial.success", "Adversarial success rate",
                                 before["adversarial"]["success"], after["adversarial"]["success"], "higher"))
        out.append(_value_finding("closed_loop.adversarial.driving_score", "Adversarial driving score",
                                  before["adversarial"]["driving_score"],
                                  after["adversarial"]["driving_score"], "higher", "%", "closed loop"))
        out.append(_value_finding("closed_loop.collision_increase_factor",
                                  "The collision increase factor (adversarial / nominal)",
                                  before["collision_increase_factor"], after["collision_increase_factor"],
                                  "lower", "x", "closed loop"))
    return out


def open_loop_findings(before: dict[str, dict[str, float]], after: dict[str, dict[str, float]]
                       ) -> list[dict[str, Any]]:
    """Findings from two ``{split: flat open-loop metrics}`` dicts (the stp3 convention for planning)."""
    out = []
    for split, b in before.items():
        a = after.get(split)
        if a is None:
            continue
        out.append(_value_finding(f"open_loop.{split}.collision_avg",
                                  f"Open-loop planning collision on {split} (stp3, avg of 1/2/3 s)",
                                  b["planning.stp3.collision_avg"], a["planning.stp3.collision_avg"],
                                  "lower", "%", "open loop", digits=2))
        out.append(_value_finding(f"open_loop.{split}.l2_avg",
                                  f"Open-loop planning L2 on {split} (stp3, avg)", b["planning.stp3.l2_avg"],
                                  a["planning.stp3.l2_avg"], "lower", "m", "open loop"))
        out.append(_value_finding(f"open_loop.{split}.min_ade", f"Motion minADE on {split}",
                                  b["motion.min_ade"], a["motion.min_ade"], "lower", "m", "open loop"))
    return out


def paired_collisions(before: list[dict[str, Any]], after: list[dict[str, Any]]) -> dict[str, Any]:
    """Episode-by-episode collision changes (records paired by scenario and seed) and McNemar's exact test.

    Returns:
        ``{"episodes": pairs, "fixed": before collided and after not, "newly_collide": the reverse,
        "p_value": two-sided exact binomial test of fixed vs newly_collide (1.0 when both are 0)}``.
    """
    after_by_key = {(r["scenario"], r["seed"]): bool(r["collided"]) for r in after}
    pairs = [(bool(r["collided"]), after_by_key[(r["scenario"], r["seed"])]) for r in before
             if (r["scenario"], r["seed"]) in after_by_key]
    fixed = sum(b and not a for b, a in pairs)
    newly = sum(a and not b for b, a in pairs)
    discordant = fixed + newly
    tail = sum(math.comb(discordant, i) for i in range(min(fixed, newly) + 1)) / 2 ** discordant
    return {"episodes": len(pairs), "fixed": fixed, "newly_collide": newly, "p_value": min(1.0, 2 * tail)}


def _rate_finding(key: str, subject: str, before: dict[str, Any], after: dict[str, Any], better: str,
                  paired: dict[str, Any] | None = None) -> dict[str, Any]:
    finding = _compare(key, subject, before["rate"], after["rate"], better, "%", "closed loop")
    finding["before_ci"], finding["after_ci"] = list(before["ci"]), list(after["ci"])
    finding["paired"] = paired
    if paired is not None and (paired["fixed"] or paired["newly_collide"]):
        finding["conclusive"] = bool(paired["p_value"] < 0.05)
    elif finding["change"] != "unchanged":
        (bl, bh), (al, ah) = before["ci"], after["ci"]
        finding["conclusive"] = bool(bh < al or ah < bl)
    finding["text"] = _sentence(finding, digits=0)
    return finding


def _value_finding(key: str, subject: str, before: float | None, after: float | None, better: str, unit: str,
                   section: str, digits: int | None = None) -> dict[str, Any]:
    finding = _compare(key, subject, before, after, better, unit, section)
    default = {"%": 0, "m": 2, "x": 2}[unit]
    finding["text"] = _sentence(finding, digits=default if digits is None else digits)
    return finding


def _compare(key: str, subject: str, before: float | None, after: float | None, better: str, unit: str,
             section: str) -> dict[str, Any]:
    defined = _finite(before) and _finite(after)
    delta = after - before if defined else None
    relative = delta / before if defined and before != 0 else None
    if not defined or delta == 0:
        change = "unchanged" if defined else "undefined"
    else:
        change = "improvement" if (delta < 0) == (better == "lower") else "regression"
    return {"id": key, "section": section, "subject": subject, "unit": unit, "better": better,
            "before": before, "after": after, "before_ci": None, "after_ci": None, "delta": delta,
            "relative": relative, "change": change, "conclusive": None}


def _sentence(f: dict[str, Any], digits: int) -> str:
    """The finding as one sentence; every number in it is formatted from the finding's own fields."""
    unit = f["unit"]
    if f["change"] == "undefined":
        return (f"{f['subject']} cannot be compared (before {_value(f['before'], unit, digits)}, after "
                f"{_value(f['after'], unit, digits)}): without a nominal collision the ratio is not finite.")
    if f["change"] != "unchanged":  # enough decimals that the two values (and so the change) visibly differ
        for _ in range(3):
            if _value(f["before"], unit, digits) != _value(f["after"], unit, digits):
                break
            digits += 1
    before = _value(f["before"], unit, digits) + _interval(f["before_ci"], digits)
    after = _value(f["after"], unit, digits) + _interval(f["after_ci"], digits)
    paired = f.get("paired")
    swaps = paired is not None and (paired["fixed"] or paired["newly_collide"])
    pairing = ""
    if swaps:
        pairing = (f"paired over {paired['episodes']} episodes: {paired['fixed']} no longer collide, "
                   f"{paired['newly_collide']} newly collide, exact McNemar p = {paired['p_value']:.2g}")
    if f["change"] == "unchanged":
        return f"{f['subject']} stayed at {after}" + (f" ({pairing})." if swaps else ".")
    verb = "fell" if f["delta"] < 0 else "rose"
    changes = []
    if unit == "%":
        changes.append(f"{_signed(100 * f['delta'], digits)} pp")
    elif unit == "m":
        changes.append(f"{_signed(f['delta'], digits)} m")
    if f["relative"] is not None:
        relative = 100 * f["relative"]
        changes.append(f"{_signed(relative, _visible_digits(relative, 0, extra=2))}%")
    text = f"{f['subject']} {verb} from {before} to {after} ({', '.join(changes)})"
    if swaps:
        text += f"; {pairing}"
    elif f["conclusive"] is False:
        text += "; the 95% intervals overlap"  # stated as a fact: overlap does not prove "no effect"
    text += "."
    return ("Regression: " + text) if f["change"] == "regression" else text


def _value(value: float | None, unit: str, digits: int) -> str:
    if not _finite(value):
        return "undefined"
    if unit == "%":
        return f"{100 * value:.{digits}f}%"
    if unit == "m":
        return f"{value:.{digits}f} m"
    return f"{value:.{digits}f}x"


def _interval(ci: list[float] | None, digits: int) -> str:
    return "" if ci is None else f" [{100 * ci[0]:.{digits}f}, {100 * ci[1]:.{digits}f}]"


def _visible_digits(change: float, digits: int, extra: int) -> int:
    """Decimals at which ``change`` no longer rounds to zero (at most ``extra`` more than ``digits``)."""
    for more in range(extra + 1):
        if round(abs(change), digits + more) != 0:
            return digits + more
    return digits + extra


def _signed(value: float, digits: int) -> str:
    text = f"{abs(value):.{digits}f}"
    if float(text) == 0:
        return f"±{text}"  # a change that rounds to zero has no sign worth printing
    return ("+" if value > 0 else MINUS) + text


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
