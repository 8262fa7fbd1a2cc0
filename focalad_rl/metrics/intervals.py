"""Confidence intervals for rates estimated from a few episodes (Wilson score interval)."""

from __future__ import annotations

import math

Z_95 = 1.959963984540054  # two-sided 95 % normal quantile


def wilson_interval(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion ``successes / n``.

    Unlike the normal (Wald) interval it stays inside [0, 1] and is not degenerate at k = 0 or k = n, which
    matters for collision rates over tens of episodes.

    Args:
        successes: k, the number of events (0 <= k <= n).
        n: number of trials.
        z: normal quantile; 1.96 for 95 %.

    Returns:
        (low, high) as fractions. With n = 0 there is no information and the interval is the whole (0.0, 1.0).

    Raises:
        ValueError: if n < 0 or k is outside [0, n].
    """
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n, got successes={successes}, n={n}")
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    # clamp: at k = 0 or k = n the bound is exactly 0 or 1 analytically, but float can stray by 1e-17
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return low, high
