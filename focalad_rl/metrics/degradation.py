"""How much a policy degrades under a shifted condition: its failure there next to its failure unshifted, on the
same (scenario, seed) pairs.

Failure is the record's (:attr:`~focalad_rl.metrics.episode_metrics.EpisodeRecord.failure`: a collision, leaving
the road, or any other ending before the time limit). The pairs are matched by (scenario, seed); under a shift
that changes the road or the traffic a seed draws another scene, so a pair shares its seed and adversary draw
order, not its exact traffic (detection noise keeps the traffic: there the pairs are the same episode).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from focalad_rl.metrics.episode_metrics import (
    EpisodeRecord,
    as_records,
    collision_increase_factor,
    json_safe,
    rate_with_interval,
)
from focalad_rl.metrics.intervals import Z_95


def shift_degradation(unshifted: Iterable[EpisodeRecord | Mapping[str, Any]],
                      shifted: Iterable[EpisodeRecord | Mapping[str, Any]], z: float = Z_95) -> dict[str, Any]:
    """Failure under a shift against failure without it, JSON-able (nan / inf become ``None``).

    Args:
        unshifted, shifted: the episode records of one policy, the same (scenario, seed) pairs in each.

    Returns:
        ``{"n", "failure", "unshifted_failure"`` (each :func:`~focalad_rl.metrics.episode_metrics.
        rate_with_interval`, a 95 % Wilson interval), ``"ratio"`` (shifted / unshifted failure rate: ``inf`` → None
        when only the shifted fails, None when neither does), ``"difference"`` (shifted − unshifted rate),
        ``"pairs": {"worse", "better"}`` (pairs failed only shifted, only unshifted)}.

    Raises:
        ValueError: the two lists do not hold the same (scenario, seed) pairs.
    """
    before = {(r.scenario, r.seed): r for r in as_records(unshifted)}
    after = {(r.scenario, r.seed): r for r in as_records(shifted)}
    if set(before) != set(after):
        odd = min(set(before) ^ set(after))
        raise ValueError(f"shifted and unshifted records are not the same episodes: (scenario, seed) {odd} is "
                         "in one only")
    n = len(before)
    failed, failed_before = sum(r.failure for r in after.values()), sum(r.failure for r in before.values())
    ratio = collision_increase_factor(failed / n, failed_before / n) if n else float("nan")
    return json_safe({
        "n": n,
        "failure": rate_with_interval(failed, n, z),
        "unshifted_failure": rate_with_interval(failed_before, n, z),
        "ratio": ratio,
        "difference": (failed - failed_before) / n if n else float("nan"),
        "pairs": {"worse": sum(after[k].failure and not before[k].failure for k in before),
                  "better": sum(before[k].failure and not after[k].failure for k in before)},
    })
