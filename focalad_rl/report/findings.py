"""Findings: each before-vs-after comparison as one plain sentence, called a change only when it is significant.

The rules (stated in the report's text as well):

* **Closed-loop rates** (failure, collision, off-road): both policies drove the same held-out episodes, so the
  records pair up by (scenario, seed). A rate *changed* only when the exact two-sided McNemar test on the
  episodes whose outcome differs gives p < :data:`SIGNIFICANCE` (0.05) after the Holm correction below.
  Nothing else (overlapping intervals, the size of the delta) makes a change.
* **Closed-loop driving score** (a per-episode score, not a rate): the exact two-sided sign test on the paired
  episodes whose score differs by at least :data:`SCORE_TIE` (1 pp), same level.
* **One family**: every closed-loop test of one before/after comparison (each rate of each group and scenario,
  the scores) is Holm-corrected over the tests that have paired episodes
  (:func:`~focalad_rl.metrics.multiple_comparisons.holm`), so the chance that any of them is called a change
  by noise stays at 0.05; the test dict keeps the raw ``p_value`` beside ``holm_p`` and ``comparisons``, and
  the text says "Holm-corrected over N comparisons".
* **Open-loop metrics** (L2, planning collision, minADE; one number per checkpoint): with several training seeds
  on a side (a list of metric dicts), a change needs the two sides' seed ranges [min, max] not to overlap
  ("beyond the seed spread"); with one checkpoint per side it needs to exceed the practical threshold of
  :data:`OPEN_LOOP_THRESHOLDS`.

Everything else reads "No significant change in … (numbers, the test)". A finding is a JSON-able dict (stored
in metrics.json; the report prints its ``text`` verbatim)::

    {"id": "closed_loop.adversarial.failure", "section": "closed loop" | "open loop",
     "subject": "adversarial failure rate", "unit": "%" | "m", "better": "lower" | "higher",
     "before": 0.8, "after": 0.6, "before_ci": [low, high] | None, "after_ci": [...] | None,
     "delta": -0.2, "relative": -0.25 | None,
     "change": "improvement" | "regression" | "no significant change" | "undefined",
     "significant": True | False | None,          # None: undefined values
     "test": {"name": "exact McNemar", "episodes", "fixed", "broken", "p_value"[, "holm_p", "comparisons"]}
           | {"name": "exact sign test", "episodes", "better", "worse", "p_value"[, "holm_p", "comparisons"]}
           | {"name": "seed spread", "before_range", "after_range", "seeds": [nb, na]}
           | {"name": "practical threshold", "relative", "absolute"},
     "text": "Adversarial failure rate fell from 80% [71, 87] to 60% [50, 69] (−20 pp, −25%): significant, …"}

Values are fractions for rates and scores (printed in percent) and metres for L2 / minADE. ``fixed`` counts
episodes that had the event before and not after, ``broken`` the reverse. A regression's text starts with
"Regression:".
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from focalad_rl.metrics.episode_metrics import EpisodeRecord
from focalad_rl.metrics.multiple_comparisons import holm

MINUS = "\u2212"  # a real minus sign: "−50%" reads better than "-50%"
SIGNIFICANCE = 0.05  # two-sided level of every exact test here
#: driving-score changes below 1 pp (≈ 4.5 m of a 450 m route) count as ties in the sign test: otherwise a
#: metre less progress in every episode would read as a significant regression
SCORE_TIE = 0.01
#: closed-loop rate findings: record key of the per-episode outcome, and the words for "had it"
OUTCOMES = {"failure": ("failure", "fail"), "collision": ("collided", "collide"),
            "off_road": ("off_road", "leave the road")}


@dataclass(frozen=True)
class Threshold:
    """The smallest open-loop change that counts with one checkpoint per side.

    Attributes:
        relative: |after − before| / before must reach this (fraction).
        absolute: and |after − before| must reach this (metric units: m, or a fraction for collision).
    """

    relative: float
    absolute: float = 0.0

    def exceeded(self, before: float, after: float) -> bool:
        delta = abs(after - before)
        relative = delta / abs(before) if before != 0 else math.inf
        return delta > 0 and delta >= self.absolute and relative >= self.relative


#: Practical thresholds, from the spread of the pretraining recipes over 3 training seeds: seed-to-seed std of
#: L2 avg is 3–5 % of its mean and of minADE 2–5 %, so 5 % relative is about one to two seed stds; planning
#: collision (a fraction of sample-steps, ~0.1–0.2 %) varies 7–19 % between seeds, so it needs 20 % relative and
#: at least 0.05 pp absolute (below that it is a handful of sample-steps).
OPEN_LOOP_THRESHOLDS = {"l2_avg": Threshold(relative=0.05), "min_ade": Threshold(relative=0.05),
                        "collision_avg": Threshold(relative=0.20, absolute=0.0005)}
OPEN_LOOP_METRICS = (  # (threshold key, metric key in the flat open-loop dict, subject, unit)
    ("collision_avg", "planning.stp3.collision_avg", "open-loop planning collision on {split} (stp3, avg)", "%"),
    ("l2_avg", "planning.stp3.l2_avg", "open-loop planning L2 on {split} (stp3, avg)", "m"),
    ("min_ade", "motion.min_ade", "motion minADE on {split}", "m"))


def closed_loop_findings(before: dict[str, Any], after: dict[str, Any], before_records: list[dict[str, Any]],
                         after_records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Findings from two :func:`focalad_rl.metrics.episode_metrics_table` dicts and their episode records.

    Order: the failure rate of the pooled adversarial episodes, of nominal, of each adversarial scenario; then
    collision and off-road rates and the driving score of pooled adversarial and nominal.
    """
    groups = []  # (id, words, picks the table entry, keeps a record's scenario)
    if before["adversarial"]["n"]:
        groups.append(("adversarial", "adversarial", lambda t: t["adversarial"], lambda s: s != "nominal"))
    if "nominal" in before["scenarios"] and "nominal" in after["scenarios"]:
        groups.append(("nominal", "nominal", lambda t: t["scenarios"]["nominal"], lambda s: s == "nominal"))
    scenarios = [(name, f"{name}", lambda t, name=name: t["scenarios"][name], lambda s, name=name: s == name)
                 for name in before["scenarios"] if name != "nominal" and name in after["scenarios"]]

    def rate(group, outcome: str, label: str):
        key, words, pick, keep = group
        mine = [[r for r in records if keep(r["scenario"])] for records in (before_records, after_records)]
        test = paired_outcomes(*mine, OUTCOMES[outcome][0])
        return test, lambda: rate_finding(f"closed_loop.{key}.{outcome}", f"{words} {label} rate",
                                          pick(before)[outcome], pick(after)[outcome], test, OUTCOMES[outcome][1])

    def score(group):
        key, words, pick, keep = group
        mine = [[r for r in records if keep(r["scenario"])] for records in (before_records, after_records)]
        test = paired_scores(*mine)
        return test, lambda: score_finding(f"closed_loop.{key}.driving_score", f"{words} driving score",
                                           pick(before)["driving_score"], pick(after)["driving_score"], test)

    planned = [rate(g, "failure", "failure") for g in groups + scenarios]
    for group in groups:
        planned += [rate(group, "collision", "collision"), rate(group, "off_road", "off-road")]
    planned += [score(group) for group in groups]
    holm_correct([test for test, _ in planned])  # one family: every paired test of this comparison
    return [build() for _, build in planned]


def holm_correct(tests: Sequence[dict[str, Any]]) -> None:
    """Add ``"holm_p"`` (Holm-adjusted p) and ``"comparisons"`` (family size) to every test in ``tests`` that
    has paired episodes; those without are not tested and stay out of the family. Changes the dicts in place."""
    family = [t for t in tests if t["episodes"]]
    adjusted, _ = holm([t["p_value"] for t in family], SIGNIFICANCE)
    for test, p in zip(family, adjusted, strict=True):
        test["holm_p"], test["comparisons"] = p, len(family)


def decisive_p(test: dict[str, Any]) -> float:
    """The p-value a finding is judged by: Holm-adjusted when the test belongs to a family, else the raw one."""
    return test.get("holm_p", test["p_value"])


def _holm_words(test: dict[str, Any]) -> str:
    if "holm_p" not in test:
        return ""
    return f", Holm-corrected over {test['comparisons']} comparisons p = {test['holm_p']:.2g}"


def open_loop_findings(before: Mapping[str, Mapping[str, float]] | Sequence[Mapping[str, Mapping[str, float]]],
                       after: Mapping[str, Mapping[str, float]] | Sequence[Mapping[str, Mapping[str, float]]]
                       ) -> list[dict[str, Any]]:
    """Findings from ``{split: flat open-loop metrics}`` of each side; a list on a side = one dict per training
    seed (the finding compares seed means and uses the seed-spread rule)."""
    befores = [before] if isinstance(before, Mapping) else list(before)
    afters = [after] if isinstance(after, Mapping) else list(after)
    out = []
    for split in befores[0]:
        if any(split not in side for side in befores + afters):
            continue
        for threshold, key, subject, unit in OPEN_LOOP_METRICS:
            out.append(value_finding(f"open_loop.{split}.{threshold}", subject.format(split=split),
                                     [side[split][key] for side in befores], [side[split][key] for side in afters],
                                     unit, OPEN_LOOP_THRESHOLDS[threshold]))
    return out


def headline_sentence(findings: list[dict[str, Any]]) -> str:
    """What changed significantly, failure rates first: e.g. "Failure rate: no significant change in any
    scenario (…, smallest p = 0.5). Also significant: open-loop planning L2 … a regression." """
    failures = [f for f in findings if f["id"].startswith("closed_loop.") and f["id"].endswith(".failure")]
    tested = [f for f in failures if f["test"]["episodes"]]
    moved = [f for f in failures if f["significant"]]
    others = [f for f in findings if f["significant"] and f not in moved]
    if moved:
        text = "Failure rate changed significantly: " + "; ".join(_short(f) for f in moved) + "."
    elif tested:
        smallest = min(tested, key=lambda f: decisive_p(f["test"]))
        family = (f"Holm-corrected over {smallest['test']['comparisons']} comparisons, "
                  if "holm_p" in smallest["test"] else "")
        text = (f"Failure rate: no significant change in any scenario (exact McNemar on the paired episodes, "
                f"{family}smallest p = {decisive_p(smallest['test']):.2g}, {smallest['subject']}).")
    else:
        text = "Failure rate: not tested, before and after share no closed-loop episode."
    if others:
        return text + " Also significant: " + "; ".join(_short(f) for f in others) + "."
    return text + f" Nothing else changed significantly (p < {SIGNIFICANCE:g}; open loop: practical thresholds)."


def paired_outcomes(before: list[dict[str, Any]], after: list[dict[str, Any]], key: str) -> dict[str, Any]:
    """Episode-by-episode changes of the boolean record field ``key`` (records paired by scenario and seed),
    with McNemar's exact test.

    Returns:
        ``{"name": "exact McNemar", "episodes": pairs, "fixed": before had it and after not, "broken": the
        reverse, "p_value": two-sided exact binomial test of fixed vs broken (1.0 when both are 0)}``.
    """
    pairs = _pairs(before, after, lambda r: bool(r[key]))
    fixed = sum(b and not a for b, a in pairs)
    broken = sum(a and not b for b, a in pairs)
    return {"name": "exact McNemar", "episodes": len(pairs), "fixed": fixed, "broken": broken,
            "p_value": exact_binomial_p(fixed, broken)}


def paired_scores(before: list[dict[str, Any]], after: list[dict[str, Any]]) -> dict[str, Any]:
    """The exact sign test on per-episode driving scores (records paired by scenario and seed; changes under
    :data:`SCORE_TIE` are ties, dropped).

    Returns:
        ``{"name": "exact sign test", "episodes": pairs, "better": after scored higher, "worse": lower,
        "p_value"}``.
    """
    pairs = _pairs(before, after, lambda r: EpisodeRecord.from_dict(r).driving_score())
    better = sum(a > b + SCORE_TIE for b, a in pairs)
    worse = sum(a < b - SCORE_TIE for b, a in pairs)
    return {"name": "exact sign test", "episodes": len(pairs), "better": better, "worse": worse,
            "p_value": exact_binomial_p(better, worse)}


def exact_binomial_p(k: int, m: int) -> float:
    """Two-sided exact binomial p of a k : m split under p = 1/2 (McNemar's and the sign test's exact form)."""
    n = k + m
    tail = sum(math.comb(n, i) for i in range(min(k, m) + 1)) / 2 ** n
    return min(1.0, 2 * tail)


def rate_finding(key: str, subject: str, before: dict[str, Any], after: dict[str, Any], test: dict[str, Any],
                 verb: str = "fail") -> dict[str, Any]:
    """A closed-loop rate (``rate_with_interval`` dicts, lower is better) judged by the paired ``test``."""
    finding = _compare(key, subject, before["rate"], after["rate"], "lower", "%", "closed loop")
    finding["before_ci"], finding["after_ci"] = list(before["ci"]), list(after["ci"])
    finding["test"] = test
    _judge(finding, decisive_p(test) < SIGNIFICANCE)
    if test["episodes"] == 0:
        evidence = "no paired episodes, so not tested"
    elif not (test["fixed"] or test["broken"]):
        evidence = f"paired over {test['episodes']} episodes: none changed outcome"
    else:
        evidence = (f"paired over {test['episodes']} episodes: {test['fixed']} no longer {verb}, "
                    f"{test['broken']} newly {verb}, exact McNemar p = {test['p_value']:.2g}{_holm_words(test)}")
    finding["text"] = _sentence(finding, 0, evidence)
    return finding


def score_finding(key: str, subject: str, before: float | None, after: float | None, test: dict[str, Any]
                  ) -> dict[str, Any]:
    """A closed-loop mean score (fraction, higher is better) judged by the paired sign ``test``."""
    finding = _compare(key, subject, before, after, "higher", "%", "closed loop")
    finding["test"] = test
    _judge(finding, decisive_p(test) < SIGNIFICANCE)
    if test["episodes"] == 0:
        evidence = "no paired episodes, so not tested"
    else:
        evidence = (f"paired over {test['episodes']} episodes: {test['better']} scored higher, {test['worse']} "
                    f"lower by at least {100 * SCORE_TIE:g} pp, exact sign test p = {test['p_value']:.2g}"
                    f"{_holm_words(test)}")
    finding["text"] = _sentence(finding, 0, evidence)
    return finding


def value_finding(key: str, subject: str, before: Sequence[float | None], after: Sequence[float | None],
                  unit: str, threshold: Threshold) -> dict[str, Any]:
    """An open-loop metric (lower is better), one value per training seed on each side."""
    defined = all(_finite(v) for v in [*before, *after])
    mean_before = sum(before) / len(before) if defined else (before[0] if len(before) == 1 else None)
    mean_after = sum(after) / len(after) if defined else (after[0] if len(after) == 1 else None)
    finding = _compare(key, subject, mean_before, mean_after, "lower", unit, "open loop")
    digits = 2 if unit == "%" else 3
    if len(before) > 1 or len(after) > 1:
        ranges = ([min(before), max(before)], [min(after), max(after)]) if defined else (None, None)
        finding["test"] = {"name": "seed spread", "before_range": ranges[0], "after_range": ranges[1],
                           "seeds": [len(before), len(after)]}
        apart = defined and (ranges[1][1] < ranges[0][0] or ranges[0][1] < ranges[1][0])
        _judge(finding, apart)
        if defined:
            evidence = (f"{'beyond' if apart else 'within'} the seed spread: before "
                        f"{_span(ranges[0], unit, digits)} over {len(before)} seed(s), after "
                        f"{_span(ranges[1], unit, digits)} over {len(after)} seed(s)")
    else:
        finding["test"] = {"name": "practical threshold", "relative": threshold.relative,
                           "absolute": threshold.absolute}
        passed = defined and threshold.exceeded(mean_before, mean_after)
        _judge(finding, passed)
        limit = f"{100 * threshold.relative:g}% relative"
        if threshold.absolute:
            limit += f" and {_value(threshold.absolute, unit, digits)} absolute"
        evidence = (f"{'beyond' if passed else 'below'} the practical threshold of {limit}, one checkpoint per "
                    "side")
    if not defined:
        evidence = "a value is not finite, so not compared"
    finding["text"] = _sentence(finding, digits, evidence)
    return finding


def _pairs(before: list[dict[str, Any]], after: list[dict[str, Any]], value: Callable[[dict[str, Any]], Any]
           ) -> list[tuple[Any, Any]]:
    after_by_key = {(r["scenario"], r["seed"]): value(r) for r in after}
    return [(value(r), after_by_key[(r["scenario"], r["seed"])]) for r in before
            if (r["scenario"], r["seed"]) in after_by_key]


def _compare(key: str, subject: str, before: float | None, after: float | None, better: str, unit: str,
             section: str) -> dict[str, Any]:
    defined = _finite(before) and _finite(after)
    delta = after - before if defined else None
    relative = delta / before if defined and before != 0 else None
    return {"id": key, "section": section, "subject": subject, "unit": unit, "better": better,
            "before": before, "after": after, "before_ci": None, "after_ci": None, "delta": delta,
            "relative": relative, "change": "undefined" if not defined else "no significant change",
            "significant": None}


def _judge(finding: dict[str, Any], significant: bool) -> None:
    """Set ``significant`` and ``change``: a direction only for a significant, nonzero, defined change."""
    if finding["change"] == "undefined":
        return
    finding["significant"] = bool(significant and finding["delta"] != 0)
    if finding["significant"]:
        lower = finding["delta"] < 0
        finding["change"] = "improvement" if lower == (finding["better"] == "lower") else "regression"


def _sentence(f: dict[str, Any], digits: int, evidence: str) -> str:
    """The finding as one sentence; every number in it is formatted from the finding's own fields."""
    unit = f["unit"]
    if f["delta"]:  # enough decimals that the two values (and so the change) visibly differ
        for _ in range(3):
            if _value(f["before"], unit, digits) != _value(f["after"], unit, digits):
                break
            digits += 1
    before = _value(f["before"], unit, digits) + _interval(f["before_ci"], digits)
    after = _value(f["after"], unit, digits) + _interval(f["after_ci"], digits)
    if f["change"] == "undefined":
        return f"{_capital(f['subject'])} cannot be compared (before {before}, after {after}): {evidence}."
    changes = []
    if f["delta"]:
        if unit == "%":
            changes.append(f"{_signed(100 * f['delta'], digits)} pp")
        else:
            changes.append(f"{_signed(f['delta'], digits)} {unit}")
        if f["relative"] is not None:
            relative = 100 * f["relative"]
            changes.append(f"{_signed(relative, _visible_digits(relative, 0, extra=2))}%")
    delta = f", {', '.join(changes)}" if changes else ""
    if not f["significant"]:
        return f"No significant change in the {f['subject']} ({before} → {after}{delta}; {evidence})."
    verb = "fell" if f["delta"] < 0 else "rose"
    text = f"{_capital(f['subject'])} {verb} from {before} to {after} ({', '.join(changes)}; {evidence})."
    return ("Regression: " + text) if f["change"] == "regression" else text


def _short(f: dict[str, Any]) -> str:
    """"adversarial failure rate 80% → 60% (p = 0.0003)": a significant finding for the headline sentence."""
    digits = 0 if f["unit"] == "%" else 3
    change = f"{f['subject']} {_value(f['before'], f['unit'], digits)} → {_value(f['after'], f['unit'], digits)}"
    test = f["test"]
    if "holm_p" in test:
        change += f" (Holm-corrected p = {test['holm_p']:.2g})"
    elif "p_value" in test:
        change += f" (p = {test['p_value']:.2g})"
    else:
        change += f" ({test['name']})"
    return change + (", a regression" if f["change"] == "regression" else "")


def _capital(text: str) -> str:
    return text[:1].upper() + text[1:]


def _value(value: float | None, unit: str, digits: int) -> str:
    if not _finite(value):
        return "undefined"
    if unit == "%":
        return f"{100 * value:.{digits}f}%"
    return f"{value:.{digits}f} {unit}"


def _span(bounds: list[float], unit: str, digits: int) -> str:
    low, high = bounds
    if low == high:
        return _value(low, unit, digits)
    if unit == "%":
        return f"{100 * low:.{digits}f}–{100 * high:.{digits}f}%"
    return f"{low:.{digits}f}–{high:.{digits}f} {unit}"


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
