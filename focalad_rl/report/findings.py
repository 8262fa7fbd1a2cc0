"""Findings: each before-vs-after comparison as one plain sentence with its delta and interval.

A finding is a JSON-able dict (it is stored in metrics.json and the report prints its ``text`` verbatim)::

    {"id": "closed_loop.adversarial.collision", "section": "closed loop", "subject": "Adversarial collision rate",
     "unit": "%" | "m" | "x", "better": "lower" | "higher",
     "before": 0.24, "after": 0.12, "before_ci": [0.17, 0.33] | None, "after_ci": [...] | None,
     "delta": -0.12, "relative": -0.5 | None, "change": "improvement" | "regression" | "unchanged",
     "conclusive": True | False | None, "text": "Adversarial collision rate fell from 24% [17, 33] to 12% [7, 20]
     (−12 pp, −50%)."}

Values are fractions for rates (printed in percent), metres for L2 / minADE, a plain ratio for the increase
factor. ``conclusive`` is false when the two 95 % Wilson intervals overlap (the sentence says so: the change may be
noise; overlap is a conservative reading, not a test), ``None`` when
the metric has no interval (open loop, means). A regression's text starts with "Regression:".
"""

from __future__ import annotations

import math
from typing import Any

MINUS = "\u2212"  # a real minus sign: "−50%" reads better than "-50%"


def closed_loop_findings(before: dict[str, Any], after: dict[str, Any]) -> list[dict[str, Any]]:
    """Findings from two :func:`focalad_rl.metrics.closed_loop_table` dicts played on the same episodes."""
    out = []
    if before["adversarial"]["n"]:
        out.append(_rate_finding("closed_loop.adversarial.collision", "Adversarial collision rate",
                                 before["adversarial"]["collision"], after["adversarial"]["collision"], "lower"))
    if "nominal" in before["scenarios"]:
        out.append(_rate_finding("closed_loop.nominal.collision", "Nominal collision rate",
                                 before["scenarios"]["nominal"]["collision"],
                                 after["scenarios"]["nominal"]["collision"], "lower"))
    for name, entry in before["scenarios"].items():
        if name != "nominal" and name in after["scenarios"]:
            out.append(_rate_finding(f"closed_loop.{name}.collision", f"Collision rate in {name}",
                                     entry["collision"], after["scenarios"][name]["collision"], "lower"))
    if before["adversarial"]["n"]:
        out.append(_rate_finding("closed_loop.adversarial.success", "Adversarial success rate",
                                 before["adversarial"]["success"], after["adversarial"]["success"], "higher"))
        out.append(_value_finding("closed_loop.adversarial.driving_score", "Adversarial driving score",
                                  before["adversarial"]["driving_score"], after["adversarial"]["driving_score"],
                                  "higher", "%", "closed loop"))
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
        out.append(_value_finding(f"open_loop.{split}.collision_avg", f"Open-loop planning collision on {split} "
                                  "(stp3, avg of 1/2/3 s)", b["planning.stp3.collision_avg"],
                                  a["planning.stp3.collision_avg"], "lower", "%", "open loop", digits=2))
        out.append(_value_finding(f"open_loop.{split}.l2_avg", f"Open-loop planning L2 on {split} (stp3, avg)",
                                  b["planning.stp3.l2_avg"], a["planning.stp3.l2_avg"], "lower", "m", "open loop"))
        out.append(_value_finding(f"open_loop.{split}.min_ade", f"Motion minADE on {split}", b["motion.min_ade"],
                                  a["motion.min_ade"], "lower", "m", "open loop"))
    return out


def _rate_finding(key: str, subject: str, before: dict[str, Any], after: dict[str, Any], better: str
                  ) -> dict[str, Any]:
    finding = _compare(key, subject, before["rate"], after["rate"], better, "%", "closed loop")
    finding["before_ci"], finding["after_ci"] = list(before["ci"]), list(after["ci"])
    if finding["change"] != "unchanged":
        (bl, bh), (al, ah) = before["ci"], after["ci"]
        finding["conclusive"] = bool(bh < al or ah < bl)
    finding["text"] = _sentence(finding, digits=0)
    return finding


def _value_finding(key: str, subject: str, before: float | None, after: float | None, better: str, unit: str,
                   section: str, digits: int | None = None) -> dict[str, Any]:
    finding = _compare(key, subject, before, after, better, unit, section)
    finding["text"] = _sentence(finding, digits=digits if digits is not None else {"%": 0, "m": 2, "x": 2}[unit])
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
                f"{_value(f['after'], unit, digits)}): without a nominal collision the ratio has no finite value.")
    if f["change"] != "unchanged":  # enough decimals that the two values (and so the change) visibly differ
        for _ in range(3):
            if _value(f["before"], unit, digits) != _value(f["after"], unit, digits):
                break
            digits += 1
    before = _value(f["before"], unit, digits) + _interval(f["before_ci"], digits)
    after = _value(f["after"], unit, digits) + _interval(f["after_ci"], digits)
    if f["change"] == "unchanged":
        return f"{f['subject']} stayed at {after}."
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
    if f["conclusive"] is False:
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
