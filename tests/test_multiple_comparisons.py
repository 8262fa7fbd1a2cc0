"""Holm's correction against values computed by hand."""

from __future__ import annotations

import pytest

from focalad_rl.metrics.multiple_comparisons import holm


def test_holm_by_hand():
    # sorted 0.01, 0.02, 0.03, 0.04 (m = 4): 4 x 0.01 = 0.04, 3 x 0.02 = 0.06, 2 x 0.03 = 0.06, 1 x 0.04 = 0.04 -> 0.06
    adjusted, significant = holm([0.03, 0.01, 0.04, 0.02])
    assert adjusted == pytest.approx([0.06, 0.04, 0.06, 0.06])
    assert significant == [False, True, False, False]
    # a step-down stops at the first failure: 0.001 x 3 = 0.003 passes, 0.04 x 2 = 0.08 does not, nor does 0.045
    adjusted, significant = holm([0.045, 0.001, 0.04])
    assert adjusted == pytest.approx([0.08, 0.003, 0.08]) and significant == [False, True, False]
    # unlike Bonferroni (0.02 x 2 = 0.04 and 0.03 x 2 = 0.06), Holm keeps both of these: 0.04 and 0.03
    assert holm([0.02, 0.03]) == (pytest.approx([0.04, 0.04]), [True, True])


def test_holm_edges():
    assert holm([]) == ([], [])
    assert holm([0.04]) == ([0.04], [True])  # a family of one is the test itself
    assert holm([0.05]) == ([0.05], [False])  # strict p < alpha, as everywhere in the project
    assert holm([0.6, 0.7, 0.9]) == (pytest.approx([1.0, 1.0, 1.0]), [False, False, False])  # capped at 1
    assert holm([0.02, 0.02, 0.5], alpha=0.1)[1] == [True, True, False]  # ties: 3 x 0.02, then 2 x 0.02
    for bad in (float("nan"), -0.1, 1.5, "0.1", True):
        with pytest.raises(ValueError, match=r"p_values\[1\]"):
            holm([0.01, bad])
    with pytest.raises(ValueError, match="alpha"):
        holm([0.01], alpha=0.0)
