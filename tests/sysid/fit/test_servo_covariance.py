"""The servo fit's covariance: the quantisation term per dwell, the linearised jackknife, the interval factor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sysid.fit.servo_covariance import batch_index, dwell_index, jackknife_covariance, servo_covariance
from tribology.errors import FitError

STEP = 2.0 * math.pi / 4096  # rad, one mx64 count


def test_a_level_read_in_one_dwell_has_the_quantisation_variance():
    """Fitting a constant to samples that all sit at one count: the estimate is off by that count's rounding error,
    uniform over one count, whatever the number of samples (variance step^2/12, not step^2/12/n)."""
    n = 500
    q = [np.full(n, 7 * STEP)]
    J = np.ones((n, 1))
    cov, sigma, _ = servo_covariance(np.zeros(n), J, q, [np.arange(n) * 0.01], STEP)
    assert cov[0, 0] == pytest.approx(STEP**2 / 12.0, rel=1e-12)  # an identity
    assert sigma == 0.0


def test_the_jackknife_matches_the_least_squares_covariance_on_white_noise(record_property):
    """A straight line through white noise in 40 groups: the linearised delete-one-group jackknife estimates the
    ordinary least-squares covariance s^2 (J'J)^-1."""
    rng = np.random.default_rng(3)
    n, groups = 8000, 40
    t = np.linspace(0.0, 1.0, n)
    J = np.column_stack([np.ones(n), t])
    y = 0.3 + 2.0 * t + rng.normal(0.0, 0.01, n)
    theta, *_ = np.linalg.lstsq(J, y, rcond=None)
    r = J @ theta - y
    cov = jackknife_covariance(r, J, np.arange(n) * groups // n)
    ols = float(r @ r) / (n - 2) * np.linalg.inv(J.T @ J)
    ratio = np.sqrt(np.diag(cov) / np.diag(ols))
    record_property("jackknife_std_over_ols", ratio.tolist())
    # measured 0.969 and 1.000 on this seeded case (2026-12-25): |ratio - 1| at most 0.031, bound 4x (a 40-group
    # std scatters by 11 % across seeds; this case's seed is fixed)
    assert np.all(np.abs(ratio - 1.0) < 0.12), ratio


def test_dwells_and_blocks_split_where_the_count_changes_and_per_recording():
    q = [np.array([0.0, 0.0, STEP, STEP, STEP]), np.array([STEP, STEP])]
    assert dwell_index(q).tolist() == [0, 0, 1, 1, 1, 2, 2]
    t = [np.arange(0.0, 2.5, 0.5), np.arange(0.0, 1.0, 0.5)]  # 2.0 s and 0.5 s long
    assert batch_index(t, 1.0).tolist() == [0, 0, 1, 1, 1, 2, 2]


def test_few_groups_widen_the_interval_factor_and_a_singular_problem_is_one_line():
    n = 400
    q = [np.round(np.sin(np.linspace(0, 3, n)) / STEP) * STEP]
    J = np.column_stack([np.ones(n), np.linspace(0, 1, n)])
    _, _, z = servo_covariance(np.full(n, 1e-4), J, q, [np.linspace(0.0, 0.5, n)], STEP)
    assert z == pytest.approx(3.182, abs=1e-3)  # Student's t, 3 degrees of freedom: four equal blocks of a short log
    with pytest.raises(FitError, match="not identifiable"):
        servo_covariance(np.zeros(n), np.ones((n, 2)), q, [np.linspace(0.0, 0.5, n)], STEP)
