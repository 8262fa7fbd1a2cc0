"""Plain-text and markdown tables shaped like the paper's: planning (L2 / collision at 1/2/3 s + Avg), motion
(minADE / minFDE / MR / EPA), closed loop per scenario with 95 % intervals, and where ELAI looks (α share and
top-k recall of the threats).

Inputs are the metric dicts of :mod:`focalad_rl.metrics` (fractions); the tables print rates in percent, as the
paper does. ``None`` / nan print as "–".
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from focalad_rl.metrics.planning import HORIZONS_S

STYLES = ("markdown", "text")
MISSING = "–"


def format_planning_table(rows: Mapping[str, Mapping[str, float]], style: str = "markdown", digits: int = 2,
                          convention: str | None = None, collision: bool = True) -> str:
    """Methods as rows, L2 (m) and collision (%) at 1 s, 2 s, 3 s and Avg as columns.

    Args:
        rows: method name → :func:`focalad_rl.metrics.planning_metrics` dict (collision as fraction).
        style: "markdown" or "text".
        digits: decimals.
        convention: if given ("stp3" / "uniad"), named in the header so the two are never mixed up.
        collision: False leaves the collision columns out (e.g. when every value is 0; say so beside it).
    """
    tag = f" [{convention}]" if convention else ""
    horizons = [f"{h}s" for h in HORIZONS_S] + ["avg"]
    header = (["Method"] + [f"L2 (m){tag} {h}" for h in horizons]
              + ([f"Col. (%){tag} {h}" for h in horizons] if collision else []))
    body = []
    for name, m in rows.items():
        body.append([name] + [_number(m.get(f"l2_{h}"), digits) for h in horizons]
                    + ([_number(_percent(m.get(f"collision_{h}")), digits) for h in horizons] if collision else []))
    return _render(header, body, style)


def format_motion_table(rows: Mapping[str, Mapping[str, float]], style: str = "markdown") -> str:
    """Methods as rows; minADE (m), minFDE (m), MR, EPA as columns (the paper's 2 / 2 / 3 / 3 decimals)."""
    header = ["Method", "minADE (m)", "minFDE (m)", "MR", "EPA"]
    body = [[name, _number(m.get("min_ade"), 2), _number(m.get("min_fde"), 2), _number(m.get("miss_rate"), 3),
             _number(m.get("epa"), 3)] for name, m in rows.items()]
    return _render(header, body, style)


def format_closed_loop_table(table: Mapping[str, Any], style: str = "markdown", digits: int = 1) -> str:
    """Per-scenario closed-loop table from :func:`focalad_rl.metrics.episode_metrics_table`.

    Rows: each scenario, then "adversarial" (pooled non-nominal) and "all". Columns: failure first (the
    headline: any ending but the time limit), then its parts collision and off-road, each in percent with a 95 %
    Wilson interval, then route completion, efficiency, comfort, driving score (success = 100 − failure, so it
    is not repeated). Where a group has highway-env's own reward (a stock env), two more columns: the mean episode
    reward, ours and the stock one. A last line gives the failure and collision increase factors and the mean
    ability.
    """
    header = ["Scenario", "n", "Failure (%) [95% CI]", "Collision (%) [95% CI]", "Off-road (%) [95% CI]",
              "Route compl. (%)", "Efficiency (%)", "Comfort (%)", "DS"]
    groups = list(table["scenarios"].items()) + [("adversarial", table["adversarial"]), ("all", table["all"])]
    groups = [(name, s) for name, s in groups if s["n"]]
    body = [[name, str(s["n"]), _rate(s.get("failure"), digits), _rate(s["collision"], digits),
             _rate(s.get("off_road"), digits), _number(_percent(s["route_completion"]), digits),
             _number(_percent(s["efficiency"]), digits), _number(_percent(s["comfort"]), digits),
             _number(_percent(s["driving_score"]), digits)]
            for name, s in groups]
    if any(s.get("stock_reward") is not None for _, s in groups):  # a suite-only table keeps its columns
        header += ["Reward", "Stock reward"]
        for row, (_, s) in zip(body, groups):
            row += [_number(s.get("reward"), 2), _number(s.get("stock_reward"), 2)]
    ability = table.get("abilities", {}).get("mean")
    footer = (f"Failure increase factor (adversarial / nominal): {_factor(table.get('failure_increase_factor'))}; "
              f"Collision increase factor (adversarial / nominal): "
              f"{_factor(table.get('collision_increase_factor'))}; mean ability: "
              f"{_number(_percent(ability), digits)}{' %' if _finite(ability) else ''}")
    return _render(header, body, style) + "\n\n" + footer


def format_shift_table(summary: Mapping[str, Mapping[str, Mapping[str, Any]]], style: str = "markdown",
                       digits: int = 1) -> str:
    """How much each policy degrades under each shift: one row per (policy, shift).

    Args:
        summary: policy → shift → :func:`focalad_rl.metrics.degradation.shift_degradation` (the closed-loop
            result's ``shift_summary``).

    Columns: episodes, failure under the shift and unshifted on the same seeds (percent, 95 % Wilson interval),
    their ratio (shifted / unshifted; "inf" when only the shifted fails), the difference in percentage points, and
    the pairs that failed only shifted / only unshifted.
    """
    header = ["Policy", "Shift", "n", "Failure (%) [95% CI]", "Unshifted (%) [95% CI]", "Ratio", "Δ (pp)",
              "Worse / better pairs"]
    body = []
    for policy, shifts in summary.items():
        for shift, d in shifts.items():
            only_shifted = d["ratio"] is None and d["failure"]["events"] > 0  # JSON stores inf as null
            body.append([policy, shift, str(d["n"]), _rate(d["failure"], digits),
                         _rate(d["unshifted_failure"], digits), "inf" if only_shifted else _factor(d["ratio"]),
                         _number(_percent(d["difference"]), digits),
                         f"{d['pairs']['worse']} / {d['pairs']['better']}"])
    return _render(header, body, style)


def format_attention_table(rows: Mapping[str, Mapping[str, Any]], style: str = "markdown", digits: int = 1) -> str:
    """Where ELAI looks, per policy and scenario (:func:`focalad_rl.evaluation.attention.summarise` entries).

    Args:
        rows: policy → {scenario or "pooled" → summary with "adversary" and "rear" parts
            (:func:`focalad_rl.metrics.attention.attention_summary`) and "lane_change_decisions"}.

    Columns per target (the adversary; the car behind in the target lane): decisions measured, mean α share (%)
    with its 95 % episode-bootstrap interval, the share a uniform α over the valid top-k would give, and top-k
    recall (%) with its 95 % Wilson interval. A policy without ELAI prints "no ELAI" in place of shares and recalls.
    """
    header = ["Policy", "Scenario", "adv. n", "adv. α share (%) [95% CI]", "adv. uniform (%)",
              "adv. top-k recall (%) [95% CI]", "lane-change n", "rear n", "rear α share (%) [95% CI]",
              "rear uniform (%)", "rear top-k recall (%) [95% CI]"]
    body = []
    for policy, scenarios in rows.items():
        for scenario, s in scenarios.items():
            cells = [policy, scenario]
            for target in ("adversary", "rear"):
                t = s[target]
                if target == "rear":
                    cells.append(str(s["lane_change_decisions"]))
                cells.append(str(t["decisions"]))
                if t["alpha_share"] is None:
                    cells += ["no ELAI" if t["decisions"] else MISSING, MISSING, MISSING]
                    continue
                cells += [_interval(t["alpha_share"], t["alpha_share_ci"], digits),
                          _number(_percent(t["uniform_share"]), digits),
                          _interval(t["topk_recall"], t["topk_recall_ci"], digits)]
            body.append(cells)
    return _render(header, body, style)


def _interval(value: float, ci: Sequence[float], digits: int) -> str:
    return f"{_number(_percent(value), digits)} [{_number(_percent(ci[0]), digits)}, " \
           f"{_number(_percent(ci[1]), digits)}]"


def _factor(value: float | None) -> str:
    return f"{_number(value, 2)}{'x' if _finite(value) else ''}"


def _rate(entry: Mapping[str, Any] | None, digits: int) -> str:
    if entry is None:  # a table written before the rate existed
        return MISSING
    low, high = entry["ci"]
    return f"{_number(_percent(entry['rate']), digits)} [{_number(_percent(low), digits)}, " \
           f"{_number(_percent(high), digits)}]"


def _percent(value: float | None) -> float | None:
    return None if value is None else 100.0 * value


def _finite(value: Any) -> bool:
    return value is not None and math.isfinite(value)


def _number(value: float | None, digits: int) -> str:
    return f"{value:.{digits}f}" if _finite(value) else MISSING


def _render(header: Sequence[str], body: Sequence[Sequence[str]], style: str) -> str:
    if style not in STYLES:
        raise ValueError(f"style must be one of {STYLES}, got {style!r}")
    if style == "markdown":
        lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|"]
        lines += ["| " + " | ".join(row) + " |" for row in body]
        return "\n".join(lines)
    widths = [max(len(str(r[i])) for r in [header, *body]) for i in range(len(header))]
    def line(row: Sequence[str]) -> str:
        return "  ".join(str(c).ljust(w) if i == 0 else str(c).rjust(w) for i, (c, w) in enumerate(zip(row, widths)))
    return "\n".join([line(header), "  ".join("-" * w for w in widths), *(line(r) for r in body)])
