"""The report's figures (matplotlib, Agg canvas: no display, no pyplot global state).

* :func:`headline_figure`: the report's first picture: failure rate (%) per scenario and pooled adversarial,
  one bar per policy (before, after, baselines, references) with its 95 % Wilson interval; a star over "after"
  where its change from "before" is significant (exact McNemar, :mod:`focalad_rl.report.findings`).
* :func:`increase_rate_figure`: the paper's Fig. IncreaseRate for our policies: per policy, bars of the
  nominal and the adversarial failure rate (%) and, on a second axis, the increase factor (adversarial /
  nominal); a second panel for open loop (planning collision, stp3 avg, on nominal-val vs adversarial-val)
  unless that panel would be empty (every value 0, see :func:`empty_panel`).
* :func:`training_curves_figure`: one panel per logged curve against frames, every logged batch a point.

All read only dicts stored in metrics.json.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from focalad_rl.report.curves import plotted_curves

NOMINAL_COLOR = "#4c72b0"
ADVERSARIAL_COLOR = "#dd8452"
FACTOR_COLOR = "#222222"
#: bar colours: before and after stand out, baselines in purples, references muted (they bound the range)
ROLE_COLORS = {"before": "#8c96a3", "after": "#1f5fbf"}
BASELINE_COLORS = ("#7b3fa0", "#b07cc6", "#d6b4e3")
REFERENCE_COLORS = {"expert": "#2e7d32", "lookahead-expert": "#8bc34a", "idm-planner": "#ef8c00",
                    "constant-velocity": "#c62828"}
OTHER_REFERENCE_COLOR = "#9e9e9e"
PANEL_TITLES = {"closed_loop": "closed loop: nominal vs pooled adversarial failure rate",
                "open_loop": "open loop: planning collision (stp3 avg), nominal-val vs adversarial-val"}
PANEL_UNITS = {"closed_loop": "failure rate (%)", "open_loop": "planning collision (%)"}
WARMUP_COLOR = "#e0e0e0"


def policy_colors(order: list[str], roles: dict[str, str]) -> dict[str, str]:
    """A fixed colour per policy name (same in every figure of a report)."""
    colors, baselines = {}, iter(BASELINE_COLORS * 4)
    for name in order:
        role = roles.get(name, "reference")
        if role in ROLE_COLORS:
            colors[name] = ROLE_COLORS[role]
        elif role == "baseline":
            colors[name] = next(baselines)
        else:
            colors[name] = REFERENCE_COLORS.get(name, OTHER_REFERENCE_COLOR)
    return colors


def headline_groups(closed_loop: dict[str, Any]) -> list[tuple[str, str]]:
    """``[(group key, axis label), ...]``: each scenario of the protocol, then the pooled adversarial episodes
    (when there are adversarial scenarios). The key is what findings ids use (``closed_loop.<key>.failure``)."""
    scenarios = list(closed_loop["protocol"]["scenarios"])
    groups = [(s, s) for s in scenarios]
    if any(s != "nominal" for s in scenarios):
        groups.append(("adversarial", "adversarial\n(pooled)"))
    return groups


def failure_entry(table: dict[str, Any], key: str) -> dict[str, Any] | None:
    """The ``failure`` rate entry of group ``key`` ("adversarial" = pooled) of a closed-loop table."""
    group = table["adversarial"] if key == "adversarial" else table["scenarios"].get(key)
    return None if not group or not group["n"] else group["failure"]


def headline_figure(closed_loop: dict[str, Any], order: list[str], roles: dict[str, str],
                    significant: dict[str, float], path: str | Path) -> Path:
    """Failure rate per scenario for every policy, with Wilson intervals, to ``path`` (PNG).

    Args:
        closed_loop: metrics.json's ``closed_loop`` ({"protocol", "policies": {name: {"table", ...}}}).
        order: policy names in report order; roles: name → role ("before", "after", "baseline", "reference").
        significant: group key → McNemar p (Holm-corrected) of the before→after failure change, only for
            significant changes.
    """
    policies = closed_loop["policies"]
    names = [n for n in order if n in policies]
    groups = headline_groups(closed_loop)
    colors = policy_colors(names, roles)
    fig = Figure(figsize=(max(8.0, 1.35 * len(groups) + 2.5), 4.3), dpi=110, layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    width = 0.84 / len(names)
    for j, name in enumerate(names):
        xs, rates, low, high = [], [], [], []
        for i, (key, _) in enumerate(groups):
            entry = failure_entry(policies[name]["table"], key)
            if entry is None or entry["rate"] is None:
                continue
            xs.append(i - 0.42 + width * (j + 0.5))
            rates.append(100 * entry["rate"])
            low.append(100 * (entry["rate"] - entry["ci"][0]))
            high.append(100 * (entry["ci"][1] - entry["rate"]))
        reference = roles.get(name) == "reference"
        ax.bar(xs, rates, width * 0.92, color=colors[name], alpha=0.55 if reference else 1.0,
               label=name + (" (reference)" if reference else ""), zorder=2)
        ax.errorbar(xs, rates, yerr=[low, high], fmt="none", ecolor="#333333", elinewidth=0.8, capsize=2,
                    zorder=3)
        for x, rate in zip(xs, rates):
            if rate == 0:  # a zero bar is invisible: write the 0 so it does not read as missing
                ax.annotate("0", (x, 0), textcoords="offset points", xytext=(0, 2), ha="center", fontsize=6,
                            color=colors[name])
    if "after" in names and "before" in names:
        j = names.index("after")
        for i, (key, _) in enumerate(groups):
            if key in significant:  # the star sits over the "after" bar's interval
                entry = failure_entry(policies["after"]["table"], key)
                ax.annotate(f"*\np={significant[key]:.1g}", (i - 0.42 + width * (j + 0.5), 100 * entry["ci"][1]),
                            textcoords="offset points", xytext=(0, 2), ha="center", va="bottom", fontsize=7,
                            fontweight="bold")
    counts = [_group_n(policies[names[0]]["table"], key) for key, _ in groups]
    ax.set_xticks(range(len(groups)), [f"{label}\nn={n}" for (_, label), n in zip(groups, counts)], fontsize=8)
    ax.set_ylim(0, 112)
    ax.set_ylabel("failure rate (%) [95% Wilson CI]")
    ax.set_yticks(range(0, 101, 20))
    ax.grid(axis="y", alpha=0.3, zorder=0)
    ax.set_axisbelow(True)
    for spine in ("top", "right"):
        ax.spines[spine].set_visible(False)
    ax.legend(fontsize=8, ncol=min(len(names), 4), loc="upper center", bbox_to_anchor=(0.5, 1.17), frameon=False)
    return _save(fig, path)


def empty_panel(rows: dict[str, dict[str, Any]]) -> bool:
    """True when a panel would show nothing: every nominal and adversarial value is 0 or undefined."""
    return all(not r.get(k) for r in rows.values() for k in ("nominal", "adversarial"))


def increase_rate_figure(increase_rate: dict[str, dict[str, dict[str, Any]]], path: str | Path) -> Path | None:
    """Draw the non-empty panels of ``increase_rate`` ({panel: {policy: {"nominal", "adversarial", "factor"}}},
    rates as fractions, factor ``None`` when undefined) to ``path`` (PNG); ``None`` (no file) when every panel
    is empty."""
    panels = [p for p in PANEL_TITLES if increase_rate.get(p) and not empty_panel(increase_rate[p])]
    if not panels:
        return None
    fig = Figure(figsize=(6.5 * len(panels), 4.0), dpi=100, layout="constrained")
    for i, panel in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), i + 1)
        rows = increase_rate[panel]
        names = list(rows)
        x = list(range(len(names)))
        width = 0.38
        nominal = [100 * (rows[n]["nominal"] or 0.0) for n in names]
        adversarial = [100 * (rows[n]["adversarial"] or 0.0) for n in names]
        ax.bar([v - width / 2 for v in x], nominal, width, label="nominal", color=NOMINAL_COLOR)
        ax.bar([v + width / 2 for v in x], adversarial, width, label="adversarial", color=ADVERSARIAL_COLOR)
        ax.set_xticks(x, names, rotation=20, ha="right")
        ax.set_ylabel(PANEL_UNITS[panel])
        ax.set_title(PANEL_TITLES[panel], fontsize=9)
        top = max(nominal + adversarial + [1.0])
        ax.set_ylim(0, top * 1.25)
        factor_axis = ax.twinx()
        factors = [rows[n]["factor"] for n in names]
        points = [(v, f) for v, f in zip(x, factors) if f is not None]
        if points:  # nan breaks the line, so it never bridges a policy without a factor
            factor_axis.plot(x, [float("nan") if f is None else f for f in factors], "o-", color=FACTOR_COLOR,
                             label="increase factor")
            for v, f in points:
                factor_axis.annotate(f"{f:.1f}x", (v, f), textcoords="offset points", xytext=(0, 6),
                                     ha="center", fontsize=8)
            factor_axis.set_ylim(0, max(p[1] for p in points) * 1.3 + 1e-9)
        for v, n in zip(x, names):
            if rows[n]["factor"] is None:  # say why there is no point instead of leaving a silent gap
                factor_axis.annotate("factor n/a", (v, 0), textcoords="offset points", xytext=(0, 4),
                                     ha="center", fontsize=7, color="#666666")
        factor_axis.set_ylabel("increase factor (adversarial / nominal)")
        handles = ax.get_legend_handles_labels()[0] + factor_axis.get_legend_handles_labels()[0]
        ax.legend(handles=handles, fontsize=8, loc="upper left")
    return _save(fig, path)


def training_curves_figure(training: dict[str, Any], path: str | Path) -> Path | None:
    """One panel per curve of ``training`` (:func:`focalad_rl.report.curves.read_training_curves`) that has a
    point, to ``path`` (PNG); ``None`` (no file) when no curve has one.

    Every logged batch is a marker; with 8 or more points a running mean (window ~1/8 of the run) is drawn over
    them, so the trend reads without hiding the batch-to-batch noise. The critic warm-up (batches where only the
    critic learns) is shaded; the failure / collision panel also shows the curriculum's adversarial share
    (dashed, right axis), since the share of hard episodes moves that rate by itself.
    """
    panels = plotted_curves(training)
    if not panels:
        return None
    curves = training["curves"]
    columns = 2 if len(panels) > 1 else 1
    rows = (len(panels) + columns - 1) // columns
    fig = Figure(figsize=(5.6 * columns, 3.0 * rows), dpi=100, layout="constrained")
    warmup_end = _warmup_end(curves.get("warmup", []))
    for i, (name, label) in enumerate(panels):
        ax = fig.add_subplot(rows, columns, i + 1)
        points = curves[name]
        frames, values = [p[0] for p in points], [p[1] for p in points]
        if warmup_end is not None:
            ax.axvspan(0, warmup_end, color=WARMUP_COLOR, zorder=0, label="critic warm-up")
        ax.plot(frames, values, "o", markersize=3.5, color="#1f5fbf", alpha=0.55 if len(points) >= 8 else 1.0,
                label="per batch", zorder=3)
        if len(points) >= 8:
            window = max(3, len(points) // 8)
            ax.plot(frames, _running_mean(values, window), "-", color="#0b2e6b", linewidth=1.8,
                    label=f"running mean ({window} batches)", zorder=4)
        elif len(points) < 3:  # too few for a trend: print the values instead of implying a line
            for f, v in points:
                ax.annotate(f"{v:.3g}", (f, v), textcoords="offset points", xytext=(0, 6), ha="center",
                            fontsize=8)
            ax.set_title(f"only {len(points)} batch(es) logged: no trend to read", fontsize=8, color="#666666")
        if name in ("failure_rate", "collision_rate"):
            ax.set_ylim(-0.03, 1.03)
            share = curves.get("adversarial_share", [])
            if share:
                twin = ax.twinx()
                twin.plot([p[0] for p in share], [p[1] for p in share], "--", color="#dd8452", linewidth=1.2,
                          label="adversarial share (curriculum)")
                twin.set_ylim(-0.03, 1.03)
                twin.set_ylabel("adversarial share", fontsize=8, color="#dd8452")
                twin.legend(fontsize=7, loc="upper right")
        ax.set_xlabel("frames (decisions)")
        ax.set_ylabel(label, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(f"fine-tuning run {Path(training['run']).name}: {len(curves[panels[0][0]])} logged batches",
                 fontsize=10)
    return _save(fig, path)


def _running_mean(values: list[float], window: int) -> list[float]:
    """Trailing mean over up to ``window`` values (shorter at the start), same length as ``values``."""
    out, total = [], 0.0
    for i, v in enumerate(values):
        total += v
        if i >= window:
            total -= values[i - window]
        out.append(total / min(i + 1, window))
    return out


def _warmup_end(points: list[list[float]]) -> float | None:
    """Frames at the end of the last warm-up batch (warmup logged as 1.0), or None without warm-up."""
    ends = [frames for frames, value in points if value]
    return max(ends) if ends else None


def _group_n(table: dict[str, Any], key: str) -> int:
    group = table["adversarial"] if key == "adversarial" else table["scenarios"].get(key, {"n": 0})
    return int(group["n"])


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")
    return path
