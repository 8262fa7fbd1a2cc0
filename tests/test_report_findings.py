"""Findings call a change an improvement or regression only when it is significant (issue 12, point 6): paired
exact McNemar on the same episodes for closed-loop rates, the sign test for the driving score, the seed spread
or a stated practical threshold for open-loop metrics. Built from real small record sets and real tables."""

from __future__ import annotations

import math

import pytest

from focalad_rl.metrics.episode_metrics import closed_loop_table
from focalad_rl.report.findings import (
    OPEN_LOOP_THRESHOLDS,
    closed_loop_findings,
    exact_binomial_p,
    headline_sentence,
    open_loop_findings,
    paired_outcomes,
    rate_finding,
)


def episode(scenario: str, seed: int, collided: bool = False, off_road: bool = False,
            progress_m: float = 300.0) -> dict:
    """One closed-loop record dict as metrics.json stores it (failure = any ending but the time limit)."""
    failed = collided or off_road
    return {"scenario": scenario, "seed": seed, "episode": seed, "collided": collided, "off_road": off_road,
            "completed": not failed, "failure": failed, "progress_m": progress_m, "route_m": 400.0,
            "mean_speed": 20.0, "traffic_speed": 20.0, "comfort_fraction": 1.0}


def records(failures: list[int], n: int = 40, scenario: str = "cut-in", how: str = "collided") -> list[dict]:
    """``n`` episodes of ``scenario`` (seeds 500000…), failing (by ``how``) on the seed offsets in ``failures``,
    plus 40 clean nominal episodes."""
    out = [episode(scenario, 500000 + i, **({how: True} if i in failures else {})) for i in range(n)]
    return out + [episode("nominal", 500000 + i) for i in range(40)]


def findings(before: list[dict], after: list[dict]) -> dict[str, dict]:
    found = closed_loop_findings(closed_loop_table(before), closed_loop_table(after), before, after)
    return {f["id"]: f for f in found}


def test_one_episode_out_of_forty_is_no_significant_change():
    before, after = records([]), records([7])
    f = findings(before, after)["closed_loop.adversarial.failure"]
    assert (f["before"], f["after"]) == (0.0, 0.025)
    assert f["test"] == {"name": "exact McNemar", "episodes": 40, "fixed": 0, "broken": 1, "p_value": 1.0,
                         "holm_p": 1.0, "comparisons": 9}
    assert f["significant"] is False and f["change"] == "no significant change"
    low, high = f["after_ci"]
    assert f["text"] == (f"No significant change in the adversarial failure rate (0% [0, 9] → 2% [{100 * low:.0f}, "
                         f"{100 * high:.0f}], +2 pp; paired over 40 episodes: 0 no longer fail, 1 newly fail, "
                         "exact McNemar p = 1, Holm-corrected over 9 comparisons p = 1).")
    assert not f["text"].startswith("Regression")


def test_zero_of_forty_against_twenty_of_forty_is_significant_both_ways():
    none, half = records([]), records(list(range(0, 40, 2)))
    worse = findings(none, half)["closed_loop.adversarial.failure"]
    assert worse["test"]["broken"] == 20 and worse["test"]["p_value"] == pytest.approx(2 / 2 ** 20)
    assert worse["significant"] is True and worse["change"] == "regression"
    assert worse["text"].startswith("Regression: Adversarial failure rate rose from 0% [0, 9] to 50% [35, 65] "
                                    "(+50 pp; paired over 40 episodes: 0 no longer fail, 20 newly fail, exact "
                                    "McNemar p = 1.9e-06, Holm-corrected over 9 comparisons p = 1.7e-05).")
    # the family: failure of pooled adversarial, nominal and cut-in, collision and off-road of the two groups,
    # their driving scores; the smallest of 9 p-values is multiplied by 9 (three tie at 2 / 2^20 here)
    assert worse["test"]["holm_p"] == pytest.approx(9 * 2 / 2 ** 20) and worse["test"]["comparisons"] == 9
    better = findings(half, none)["closed_loop.cut-in.failure"]
    assert better["change"] == "improvement" and better["test"]["fixed"] == 20
    assert better["text"].startswith("Cut-in failure rate fell from 50% [35, 65] to 0% [0, 9] (\u221250 pp, "
                                     "\u2212100%; paired over 40 episodes")


def one_rate(before: list[dict], after: list[dict]) -> dict:
    """The adversarial failure finding as a single test (no family to correct over)."""
    tables = [closed_loop_table(r)["adversarial"]["failure"] for r in (before, after)]
    adversarial = [[r for r in side if r["scenario"] != "nominal"] for side in (before, after)]
    return rate_finding("closed_loop.adversarial.failure", "adversarial failure rate", *tables,
                        paired_outcomes(*adversarial, "failure"))


def test_pairing_decides_not_interval_overlap():
    # 10/40 → 4/40: the Wilson intervals overlap, yet all 6 changed episodes went one way (p = 2/64 < 0.05)
    before, after = records(list(range(10))), records(list(range(4)))
    f = one_rate(before, after)
    assert f["before_ci"][0] < f["after_ci"][1], "the intervals overlap"
    assert f["test"]["p_value"] == pytest.approx(2 / 2 ** 6) and f["change"] == "improvement"
    assert "Holm" not in f["text"]
    # the same two rates, but the failures swapped episodes: 8 fixed, 2 broken → p = 0.11, no change claimed
    shuffled = records(list(range(8, 12)))
    g = one_rate(before, shuffled)
    assert (g["before"], g["after"]) == (f["before"], f["after"])
    assert (g["test"]["fixed"], g["test"]["broken"]) == (8, 2)
    assert g["test"]["p_value"] == pytest.approx(2 * (1 + 10 + 45) / 2 ** 10)
    assert g["change"] == "no significant change" and g["text"].startswith("No significant change")


def test_failure_counts_off_road_endings_that_collision_misses():
    before, after = records([]), records(list(range(12)), how="off_road")
    f = findings(before, after)
    assert f["closed_loop.adversarial.failure"]["change"] == "regression"
    assert f["closed_loop.adversarial.off_road"]["change"] == "regression"
    assert "12 newly leave the road" in f["closed_loop.adversarial.off_road"]["text"]
    collision = f["closed_loop.adversarial.collision"]
    assert collision["change"] == "no significant change"
    assert collision["text"] == ("No significant change in the adversarial collision rate (0% [0, 9] → 0% [0, 9]; "
                                 "paired over 40 episodes: none changed outcome).")
    nominal = f["closed_loop.nominal.failure"]
    assert nominal["test"]["episodes"] == 40 and nominal["change"] == "no significant change"
    # order: failure first (pooled adversarial, nominal, each scenario), then collision / off-road / score
    assert list(f)[:3] == ["closed_loop.adversarial.failure", "closed_loop.nominal.failure",
                           "closed_loop.cut-in.failure"]


def test_driving_score_uses_the_paired_sign_test():
    before = records([])
    after = [dict(r, progress_m=360.0) if r["scenario"] == "cut-in" and r["seed"] < 500012 else r for r in before]
    f = findings(before, after)["closed_loop.adversarial.driving_score"]
    assert f["test"] == {"name": "exact sign test", "episodes": 40, "better": 12, "worse": 0,
                         "p_value": pytest.approx(2 / 2 ** 12), "holm_p": pytest.approx(9 * 2 / 2 ** 12),
                         "comparisons": 9}
    assert f["change"] == "improvement" and f["after"] == pytest.approx((28 * 0.75 + 12 * 0.9) / 40)
    few = [dict(r, progress_m=360.0) if r["scenario"] == "cut-in" and r["seed"] < 500007 else r for r in before]
    assert findings(before, few)["closed_loop.adversarial.driving_score"]["change"] == "no significant change"


def open_loop(l2: float, collision: float = 0.0, ade: float = 1.0) -> dict:
    return {"planning.stp3.l2_avg": l2, "planning.stp3.collision_avg": collision, "motion.min_ade": ade}


def test_open_loop_practical_thresholds_with_one_checkpoint_per_side():
    assert OPEN_LOOP_THRESHOLDS["l2_avg"].relative == 0.05
    found = {f["id"]: f for f in open_loop_findings({"adversarial-val": open_loop(1.0, 0.0010, 1.2)},
                                                    {"adversarial-val": open_loop(0.96, 0.0013, 1.10)})}
    l2 = found["open_loop.adversarial-val.l2_avg"]
    assert l2["change"] == "no significant change" and l2["relative"] == pytest.approx(-0.04)
    assert l2["text"] == ("No significant change in the open-loop planning L2 on adversarial-val (stp3, avg) "
                          "(1.000 m → 0.960 m, \u22120.040 m, \u22124%; below the practical threshold of 5% "
                          "relative, one checkpoint per side).")
    collision = found["open_loop.adversarial-val.collision_avg"]  # +30% relative but only 0.03 pp
    assert collision["change"] == "no significant change" and "0.05% absolute" in collision["text"]
    ade = found["open_loop.adversarial-val.min_ade"]  # −8.3%, printed as −8%
    assert ade["change"] == "improvement" and ade["text"].startswith(
        "Motion minADE on adversarial-val fell from 1.200 m to 1.100 m (\u22120.100 m, \u22128%; beyond the "
        "practical threshold")
    zero = open_loop_findings({"nominal-val": open_loop(0.2)}, {"nominal-val": open_loop(0.2)})[0]
    assert zero["change"] == "no significant change" and zero["significant"] is False


def test_open_loop_seed_spread_when_several_seeds_are_given():
    before = {"adversarial-val": open_loop(1.0)}
    overlapping = [{"adversarial-val": open_loop(v)} for v in (0.90, 0.93, 1.02)]  # mean −5%, one seed worse
    f = open_loop_findings(before, overlapping)[1]
    assert f["after"] == pytest.approx(0.95) and f["test"]["name"] == "seed spread"
    assert f["change"] == "no significant change"
    assert "within the seed spread: before 1.000 m over 1 seed(s), after 0.900–1.020 m over 3 seed(s)" in f["text"]
    apart = [{"adversarial-val": open_loop(v)} for v in (0.97, 0.98, 0.99)]  # only −2%, but every seed lower
    g = open_loop_findings(before, apart)[1]
    assert g["change"] == "improvement" and g["test"]["after_range"] == [0.97, 0.99]
    nan = open_loop_findings(before, {"adversarial-val": open_loop(math.nan)})[1]
    assert nan["change"] == "undefined" and "not finite" in nan["text"]


def test_headline_sentence_names_only_significant_changes():
    before, after = records([]), records([3])
    quiet = headline_sentence(closed_loop_findings(closed_loop_table(before), closed_loop_table(after), before,
                                                   after))
    assert quiet == ("Failure rate: no significant change in any scenario (exact McNemar on the paired episodes, "
                     "Holm-corrected over 9 comparisons, smallest p = 1, adversarial failure rate). Nothing else changed significantly (p < 0.05; "
                     "open loop: practical thresholds).")
    loud = records(list(range(20)))
    found = closed_loop_findings(closed_loop_table(before), closed_loop_table(loud), before, loud)
    found += open_loop_findings({"nominal-val": open_loop(0.2)}, {"nominal-val": open_loop(0.3)})
    text = headline_sentence(found)
    assert text.startswith("Failure rate changed significantly: adversarial failure rate 0% → 50% (Holm-corrected "
                           "p = 1.7e-05), "
                           "a regression; cut-in failure rate 0% → 50%")
    assert "nominal failure" not in text
    also = text.split("Also significant: ")[1]
    assert also.startswith("adversarial collision rate 0% → 50% (Holm-corrected p = 1.7e-05), a regression;")
    assert also.endswith("open-loop planning L2 on nominal-val (stp3, avg) 0.200 m → 0.300 m (practical threshold), "
                         "a regression.")


def test_exact_binomial_p():
    assert exact_binomial_p(0, 0) == 1.0
    assert exact_binomial_p(6, 1) == pytest.approx(2 * 8 / 128)
    assert exact_binomial_p(1, 6) == exact_binomial_p(6, 1)
    assert exact_binomial_p(5, 5) == 1.0
