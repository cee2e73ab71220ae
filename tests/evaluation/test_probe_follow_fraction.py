"""follow_fraction: how far a swapped input carries the executed grasp force towards the other frame's label."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_umift.evaluation.probe import follow_fraction


def test_counts_only_the_pairs_that_straddle_the_grasp_and_averages_their_fractions():
    own_label = np.array([0.0, 15.0, 14.0, 0.0])
    other_label = np.array([15.0, 0.0, 15.0, 1.0])  # the last two pairs are in one phase
    own = np.array([1.0, 14.0, 13.0, 0.5])
    swapped = np.array([13.0, 11.0, 20.0, 30.0])  # +12 of +15 (0.8); -3 of -15 (0.2); the rest ignored
    pairs, fraction = follow_fraction(own, swapped, own_label, other_label, min_gap=5.0)
    assert pairs == 2
    assert fraction == pytest.approx((0.8 + 0.2) / 2)


def test_an_input_the_policy_ignores_scores_zero_and_one_it_reads_against_the_label_scores_negative():
    own_label, other_label = np.array([0.0, 16.0]), np.array([16.0, 0.0])
    own = np.array([0.0, 16.0])
    assert follow_fraction(own, own, own_label, other_label, min_gap=5.0) == (2, 0.0)
    assert follow_fraction(own, own - np.array([8.0, -8.0]), own_label, other_label, min_gap=5.0) == (2, -0.5)


def test_no_straddling_pair_gives_none_and_a_non_positive_gap_is_refused():
    same = np.full(3, 14.0)
    assert follow_fraction(same, same + 1.0, same, same, min_gap=5.0) == (0, None)
    with pytest.raises(ValueError, match="min_gap must be positive"):
        follow_fraction(same, same, same, same, min_gap=0.0)
