"""Holm's step-down correction for a family of hypothesis tests (Holm 1979).

When a report tests m comparisons at level α each, the chance that at least one "significant" result is noise
grows with m. Holm's procedure keeps that family-wise error rate at α for any dependence between the tests and
is uniformly more powerful than Bonferroni: sort the p-values p_(1) ≤ … ≤ p_(m); the adjusted value of the i-th is

    p̃_(i) = max_{j ≤ i} min(1, (m − j + 1) · p_(j)),

and a comparison is significant when its adjusted p-value is below α (the project's strict "p < α").
"""

from __future__ import annotations

import math
from collections.abc import Sequence


def holm(p_values: Sequence[float], alpha: float = 0.05) -> tuple[list[float], list[bool]]:
    """(Holm-adjusted p-values, significant at ``alpha``), both in the order of ``p_values``.

    Args:
        p_values: the family's raw p-values, each in [0, 1]. An empty family gives ``([], [])``.
        alpha: family-wise level in (0, 1).

    Raises:
        ValueError: naming the first p-value that is not a number in [0, 1], or a bad ``alpha``.
    """
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"holm: alpha = {alpha} must lie in (0, 1)")
    for i, p in enumerate(p_values):
        if isinstance(p, bool) or not isinstance(p, (int, float)) or math.isnan(p) or not 0.0 <= p <= 1.0:
            raise ValueError(f"holm: p_values[{i}] = {p!r} is not a p-value in [0, 1]")
    m = len(p_values)
    order = sorted(range(m), key=lambda i: p_values[i])
    adjusted = [0.0] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * float(p_values[i])))  # step-down: never below an earlier one
        adjusted[i] = running
    return adjusted, [p < alpha for p in adjusted]
