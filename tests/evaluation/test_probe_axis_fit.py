"""The probe's per-axis fit: slope and correlation of executed on labelled motion, one axis at a time."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lerobot_umift.evaluation.probe import axis_fit


def test_a_policy_that_leaves_out_one_axis_scores_zero_there_and_one_elsewhere():
    rng = np.random.default_rng(0)
    labelled = rng.normal(0.0, 0.015, (200, 3))
    executed = labelled.copy()
    executed[:, 0] = 0.002  # never moves in x
    executed[:, 1] *= 0.5  # does half the y motion
    (x_slope, x_r), (y_slope, y_r), (z_slope, z_r) = axis_fit(labelled, executed)
    assert x_slope == 0.0 and x_r is None
    assert y_slope == pytest.approx(0.5) and y_r == pytest.approx(1.0)
    assert z_slope == pytest.approx(1.0) and z_r == pytest.approx(1.0)


def test_noise_lowers_the_correlation_but_not_the_slope_of_an_unbiased_policy():
    rng = np.random.default_rng(1)
    labelled = rng.normal(0.0, 0.015, (5000, 1))
    executed = labelled + rng.normal(0.0, 0.015, (5000, 1))
    ((slope, r),) = axis_fit(labelled, executed)
    assert slope == pytest.approx(1.0, abs=0.05)
    assert r == pytest.approx(1 / math.sqrt(2), abs=0.03)


def test_constant_labels_give_no_fit_and_mismatched_shapes_are_refused():
    assert axis_fit(np.ones((5, 1)), np.arange(5.0)[:, None]) == ((None, None),)
    with pytest.raises(ValueError, match=r"\(N, D\) arrays of one shape"):
        axis_fit(np.zeros((5, 3)), np.zeros((4, 3)))
