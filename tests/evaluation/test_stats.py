"""Success-count statistics the report prints: Wilson intervals and the one-sided Fisher exact test."""

from __future__ import annotations

import pytest

from lerobot_umift.evaluation.stats import fisher_one_sided, wilson_interval


def test_wilson_interval_matches_the_closed_form_and_stays_inside_0_1():
    assert wilson_interval(4, 10) == pytest.approx((0.1682, 0.6873), abs=1e-4)
    low, high = wilson_interval(0, 10)
    assert low == 0.0 and high == pytest.approx(0.2775, abs=1e-4)  # 0/10 still allows up to 28 %
    low, high = wilson_interval(10, 10)
    assert low == pytest.approx(0.7225, abs=1e-4) and high == pytest.approx(1.0)
    # More episodes at the same rate: a narrower interval around it.
    narrow = wilson_interval(40, 100)
    assert narrow[0] > 0.1682 and narrow[1] < 0.6873 and narrow[0] < 0.4 < narrow[1]


def test_fisher_one_sided_is_the_hypergeometric_tail():
    # Fisher's tea tasting: 8 cups, 4 of each; all 4 right has p = 1/70, 3 of 4 right 17/70.
    assert fisher_one_sided(4, 4, 0, 4) == pytest.approx(1 / 70)
    assert fisher_one_sided(3, 4, 1, 4) == pytest.approx(17 / 70)
    assert fisher_one_sided(0, 10, 5, 10) == pytest.approx(1.0)  # A scoring nothing is never "ahead"
    assert fisher_one_sided(18, 50, 6, 50) == pytest.approx(0.004558, abs=1e-6)
    # Swapping the roles: the evidence for A > B is not evidence for B > A.
    assert fisher_one_sided(6, 50, 18, 50) > 0.99


def test_impossible_counts_are_refused():
    with pytest.raises(ValueError, match="successes <= episodes"):
        wilson_interval(11, 10)
    with pytest.raises(ValueError, match="episodes >= 1"):
        fisher_one_sided(0, 0, 1, 5)
