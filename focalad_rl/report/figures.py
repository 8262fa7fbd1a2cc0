"""The report's figures (matplotlib, Agg canvas: no display, no pyplot global state).

* :func:`increase_rate_figure`: the paper's Fig. IncreaseRate for our policies: per policy, bars of the
  nominal and the adversarial collision rate (%) and, on a second axis, the increase factor (adversarial /
  nominal) as a line with its value written beside each point; one panel for closed loop (the nominal vs
  adversarial suites), one for open loop (planning collision, stp3 avg, on nominal-val vs adversarial-val)
  when the report has it.
* :func:`training_curves_figure`: episode return, collision rate and KL to the prior against frames.

Both read only the dicts stored in metrics.json (``increase_rate``, ``training``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

NOMINAL_COLOR = "#4c72b0"
ADVERSARIAL_COLOR = "#dd8452"
FACTOR_COLOR = "#222222"
PANEL_TITLES = {"closed_loop": "closed loop: nominal vs adversarial suites",
                "open_loop": "open loop: planning collision (stp3 avg), nominal-val vs adversarial-val"}


def increase_rate_figure(increase_rate: dict[str, dict[str, dict[str, Any]]], path: str | Path) -> Path:
    """Draw ``increase_rate`` ({panel: {policy: {"nominal", "adversarial", "factor"}}}, rates as fractions,
    factor ``None`` when undefined) to ``path`` (PNG)."""
    from matplotlib.figure import Figure

    panels = [p for p in PANEL_TITLES if increase_rate.get(p)]
    fig = Figure(figsize=(6.5 * len(panels), 4.0), dpi=100, layout="constrained")
    for i, panel in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), i + 1)
        rows = increase_rate[panel]
        names = list(rows)
        x = list(range(len(names)))
        width = 0.38
        nominal = [100 * rows[n]["nominal"] for n in names]
        adversarial = [100 * rows[n]["adversarial"] for n in names]
        ax.bar([v - width / 2 for v in x], nominal, width, label="nominal", color=NOMINAL_COLOR)
        ax.bar([v + width / 2 for v in x], adversarial, width, label="adversarial", color=ADVERSARIAL_COLOR)
        ax.set_xticks(x, names, rotation=20, ha="right")
        ax.set_ylabel("collision rate (%)")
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


def training_curves_figure(training: dict[str, Any], path: str | Path) -> Path:
    """Draw ``training["curves"]`` ({name: [[frames, value], ...]}) as one panel per curve to ``path``."""
    from matplotlib.figure import Figure

    from focalad_rl.report.curves import CURVES

    fig = Figure(figsize=(12.0, 3.2), dpi=100, layout="constrained")
    for i, (name, label) in enumerate(CURVES.items()):
        ax = fig.add_subplot(1, len(CURVES), i + 1)
        points = training["curves"].get(name, [])
        if points:
            ax.plot([p[0] for p in points], [p[1] for p in points], "o-", markersize=3)
        else:
            ax.text(0.5, 0.5, "no finite values logged", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel("frames (decisions)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.suptitle(f"fine-tuning run {Path(training['run']).name}", fontsize=10)
    return _save(fig, path)


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")
    return path
