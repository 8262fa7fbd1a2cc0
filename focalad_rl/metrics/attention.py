"""Where ELAI looks: the α mass and top-k membership of one agent slot, and their summary over decisions.

Pure functions of ELAI's outputs for one scene (``topk_index`` [k] int, ``topk_valid`` [k] bool, ``alpha`` [k]
summing to 1 over the valid picks; focalad_rl/model/elai.py) and of lists of per-decision values. Which slot
matters (the scenario's adversary, the car behind in the lane the ego changes into) is the evaluation layer's
question (focalad_rl/evaluation/attention.py); this module only measures a given slot.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from focalad_rl.metrics.intervals import wilson_interval

BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0


def slot_attention(topk_index: np.ndarray, topk_valid: np.ndarray, alpha: np.ndarray, slot: int
                   ) -> tuple[float, bool]:
    """(α mass on agent ``slot``, whether ``slot`` is among the valid top-k) for one scene.

    Args:
        topk_index: [k] int, the selected slots. topk_valid: [k] bool. alpha: [k], 0 where not valid.
        slot: the agent slot in [0, N).
    """
    topk_index, topk_valid, alpha = np.asarray(topk_index), np.asarray(topk_valid, dtype=bool), np.asarray(alpha)
    if not topk_index.shape == topk_valid.shape == alpha.shape or topk_index.ndim != 1:
        raise ValueError(f"topk_index, topk_valid and alpha must all be [k], got {topk_index.shape}, "
                         f"{topk_valid.shape}, {alpha.shape}")
    picked = (topk_index == slot) & topk_valid
    return float(alpha[picked].sum()), bool(picked.any())


def attention_summary(shares: Sequence[float], hits: Sequence[bool], uniform: Sequence[float],
                      episodes: Sequence[object]) -> dict:
    """Mean α share and top-k recall of one kind of target over the decisions where it was measured.

    Args:
        shares: per decision, the α mass on the target (in [0, 1]).
        hits: per decision, whether the target was in the valid top-k.
        uniform: per decision, 1 / (number of valid top-k picks): the share a uniform α would give a picked agent.
        episodes: per decision, its episode's key: the α-share interval resamples whole episodes, since the
            decisions of one episode are not independent.

    Returns:
        ``{"decisions": n, "episodes": distinct episodes, "alpha_share": mean, "alpha_share_ci": [low, high]
        (95 % bootstrap over episodes), "uniform_share": mean, "topk_recall": rate, "topk_recall_ci": 95 % Wilson
        over decisions}``; the means and intervals are ``None`` when n = 0.
    """
    n = len(shares)
    if not n == len(hits) == len(uniform) == len(episodes):
        raise ValueError(f"shares, hits, uniform and episodes must have one entry per decision, got {len(shares)}, "
                         f"{len(hits)}, {len(uniform)}, {len(episodes)}")
    keys = list(dict.fromkeys(episodes))
    if n == 0:
        return {"decisions": 0, "episodes": 0, "alpha_share": None, "alpha_share_ci": None, "uniform_share": None,
                "topk_recall": None, "topk_recall_ci": None}
    shares_ = np.asarray(shares, dtype=np.float64)
    k = int(np.sum(hits))
    return {"decisions": n, "episodes": len(keys), "alpha_share": float(shares_.mean()),
            "alpha_share_ci": list(_episode_bootstrap(shares_, [keys.index(e) for e in episodes], len(keys))),
            "uniform_share": float(np.mean(uniform)), "topk_recall": k / n,
            "topk_recall_ci": list(wilson_interval(k, n))}


def _episode_bootstrap(values: np.ndarray, cluster: list[int], clusters: int) -> tuple[float, float]:
    """95 % percentile interval of the decision-weighted mean when whole episodes are resampled."""
    cluster_ = np.asarray(cluster)
    sums = np.bincount(cluster_, weights=values, minlength=clusters)
    counts = np.bincount(cluster_, minlength=clusters).astype(np.float64)
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    draws = rng.integers(0, clusters, size=(BOOTSTRAP_RESAMPLES, clusters))
    means = sums[draws].sum(axis=1) / counts[draws].sum(axis=1)
    low, high = np.quantile(means, [0.025, 0.975])
    return float(low), float(high)
